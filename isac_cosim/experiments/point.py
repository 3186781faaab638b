"""One sweep point: a normal run (``runner.prepare`` + ``runner.execute``) in the current process.

A point travels as a plain JSON-able task (the resolved configuration as a mapping, absolute paths), so it runs
the same in a child process of the local backend (``python -m isac_cosim.experiments.point TASK RESULT``) and in
a Ray worker. :func:`execute_point` never raises for a failing run: it returns ``status: failed`` with a one-line
error and writes the traceback of an unexpected exception to ``RUN_DIR/error.txt``.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import signal
import sys
import time
import traceback
from pathlib import Path

from isac_cosim.experiments.results import write_json_atomic
from isac_cosim.jsonio import json_safe
from isac_cosim.signals import raise_interrupt
from isac_cosim.threads import THREAD_ENV, pin_threads

"""One BLAS/torch thread per point: the sweep's parallelism is across points (one CPU each)."""


def task_of(point, record: bool, command: str = "sweep") -> dict:
    """The JSON-able task of a :class:`~isac_cosim.experiments.sweep.Point`; ``command`` (``sweep`` or
    ``evaluate``) heads the command line in the run's manifest."""
    return {"point_id": point.point_id, "scenario": point.scenario,
            "route_files": list(point.route_files) if point.route_files else None, "config": point.config,
            "policy": point.policy, "seed": point.seed, "duration_s": point.duration_s,
            "run_dir": str(Path(point.run_dir).resolve()), "record": record, "command": command}


def execute_point(task: dict) -> dict:
    """Run one point here; returns {point_id, status, error, metrics, wall_s, host}."""
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    pin_threads()
    t0 = time.perf_counter()
    run_dir = Path(task["run_dir"])
    if task.get("clear_run_dir") and run_dir.exists():
        shutil.rmtree(run_dir)
    status, error, metrics = "failed", None, {}
    try:
        from isac_cosim import runner
        from isac_cosim.config import load_config
        from isac_cosim.errors import NumericalError, UserError

        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(1)
        try:
            cfg = load_config(None, extra=task["config"])
            run = runner.prepare(task["scenario"], cfg, task["route_files"], task["policy"], task.get("duration_s"))
            argv = [task.get("command", "sweep"), task["point_id"], task["policy"], str(task["seed"])]
            metrics = runner.execute(run, run_dir, argv=argv, record=task["record"])
            status = "ok"
        except (UserError, NumericalError) as exc:
            error = str(exc)
    except KeyboardInterrupt:
        error = "interrupted"
        metrics = _read_metrics(run_dir)
    except Exception as exc:  # a failing point is recorded, not raised: the sweep goes on
        error = f"{type(exc).__name__}: {exc}".splitlines()[0][:500]
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "error.txt").write_text(traceback.format_exc())
    return {"point_id": task["point_id"], "status": status, "error": error, "metrics": json_safe(metrics),
            "wall_s": round(time.perf_counter() - t0, 3), "host": platform.node()}


def _read_metrics(run_dir: Path) -> dict:
    try:
        return json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return {}


def _die_with_parent(parent_pid: int) -> None:
    """Ask Linux to send SIGTERM when the sweep process dies (even by SIGKILL), so no orphan keeps running a point
    that a resumed sweep would start again. Elsewhere a no-op."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        return
    if os.getppid() != parent_pid:
        os.kill(os.getpid(), signal.SIGTERM)


def main(argv: list[str] | None = None) -> int:
    """``python -m isac_cosim.experiments.point TASK.json RESULT.json PARENT_PID`` (the local backend's child)."""
    task_path, result_path, parent = (argv if argv is not None else sys.argv[1:])[:3]

    signal.signal(signal.SIGTERM, raise_interrupt)
    _die_with_parent(int(parent))
    task = json.loads(Path(task_path).read_text())
    result = execute_point(task)
    write_json_atomic(Path(result_path), result)
    return 0 if result["status"] == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
