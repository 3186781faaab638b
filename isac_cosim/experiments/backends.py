"""Where sweep points run: child processes on this machine (``local``) or Ray tasks (``ray``, on this machine or a
cluster). Both call :func:`~isac_cosim.experiments.point.execute_point` on the same JSON-able task in a fresh
process (libsumo holds one simulation per process), one CPU per point, and report each result to the caller as
soon as it is known, in the caller's thread.

Ray (the ``distributed`` extra) is imported only here, only when the ``ray`` backend is chosen.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from io import BufferedWriter
from pathlib import Path
from typing import Any

from isac_cosim.errors import UserError
from isac_cosim.threads import THREAD_ENV

OnResult = Callable[[dict, dict], None]
"""Called with (task, result) for each finished point."""

BACKENDS = ("local", "ray")
RAY_INSTALL_HINT = "pip install 'isac-cosim[distributed]'"


def check_backend(name: str) -> None:
    """Raise UserError (one line) if the backend is unknown or its package is missing: before any point runs."""
    if name not in BACKENDS:
        raise UserError(f"--backend {name}: expected one of {', '.join(BACKENDS)}")
    if name == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise UserError(f"--backend ray: Ray is not installed ({RAY_INSTALL_HINT})") from None


def _fresh_run_dir(task: dict) -> Path:
    run_dir = Path(task["run_dir"])
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    return run_dir


def _failed(task: dict, error: str) -> dict:
    return {"point_id": task["point_id"], "status": "failed", "error": error, "metrics": {}, "wall_s": None}


def _child_env() -> dict[str, str]:
    import isac_cosim

    env = dict(os.environ)
    env.update(THREAD_ENV)
    root = str(Path(isac_cosim.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def run_local(tasks: list[dict], workers: int, on_result: OnResult, poll_s: float = 0.05) -> None:
    """Run every task in its own child process, at most ``workers`` at a time.

    A child that fails or dies is a failed point (its log is ``RUN_DIR/point.log``). On an exception here
    (KeyboardInterrupt, SIGTERM turned into one) the running children get SIGTERM, so each writes its metrics
    marked interrupted, and the exception propagates; children also get SIGTERM if this process is killed.
    """
    pending = list(tasks)
    running: dict[subprocess.Popen, tuple[dict, Path, BufferedWriter]] = {}
    env = _child_env()
    try:
        while pending or running:
            while pending and len(running) < workers:
                task = pending.pop(0)
                run_dir = _fresh_run_dir(task)
                task_path, result_path = run_dir / "point_task.json", run_dir / "point_result.json"
                task_path.write_text(json.dumps(task))
                log = open(run_dir / "point.log", "wb")
                proc = subprocess.Popen([sys.executable, "-m", "isac_cosim.experiments.point", str(task_path),
                                         str(result_path), str(os.getpid())], stdout=log, stderr=subprocess.STDOUT,
                                        stdin=subprocess.DEVNULL, env=env)
                running[proc] = (task, result_path, log)
            done = [p for p in running if p.poll() is not None]
            if not done:
                time.sleep(poll_s)
                continue
            for proc in done:
                task, result_path, log = running.pop(proc)
                log.close()
                on_result(task, _child_result(task, proc.returncode, result_path))
    finally:
        for proc in running:
            proc.terminate()
        for proc, (_, _, log) in running.items():
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            log.close()


def _child_result(task: dict, returncode: int, result_path: Path) -> dict:
    try:
        result = json.loads(result_path.read_text())
        result_path.unlink()
        return result
    except (OSError, ValueError):
        log = Path(task["run_dir"]) / "point.log"
        tail = ""
        try:
            lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
            tail = f": {lines[-1][:300]}" if lines else ""
        except OSError:
            pass
        return _failed(task, f"the point's process exited with code {returncode} without a result{tail}")


def run_ray(tasks: list[dict], workers: int | None, on_result: OnResult, address: str | None = None) -> None:
    """Run every task as a Ray task (one CPU each, a fresh worker process per task: ``max_calls=1``).

    Without ``address`` (and without ``RAY_ADDRESS`` in the environment) a local Ray instance with ``workers``
    CPUs is started and stopped again; with one, the tasks go to that cluster (``ray.init(address=...)``), whose
    workers must have isac-cosim installed and see the scenario files and the output folder at the same paths.
    """
    import logging

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report from a sweep (and none is reachable here)
    import ray

    from isac_cosim.experiments.point import execute_point

    started = False
    if not ray.is_initialized():
        address = address or os.environ.get("RAY_ADDRESS") or None
        kwargs: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING, "include_dashboard": False}
        if address is None:
            kwargs["num_cpus"] = workers or os.cpu_count() or 1
        ray.init(address=address, **kwargs)
        started = True
    remote = ray.remote(num_cpus=1, max_calls=1)(execute_point).options(runtime_env={"env_vars": dict(THREAD_ENV)})
    refs: dict = {}
    try:
        for task in tasks:
            refs[remote.remote({**task, "clear_run_dir": True})] = task
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                task = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    result = _failed(task, f"Ray task failed: {str(exc).strip().splitlines()[0][:300]}")
                on_result(task, result)
    finally:
        for ref in refs:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
