"""Run a validated sweep: skip what a previous run finished (``--resume``), run the rest on a backend, record each
point as it finishes (its point file, then the tables, both atomically), and go on past failed points.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from isac_cosim.errors import UserError
from isac_cosim.experiments import backends
from isac_cosim.experiments.point import task_of
from isac_cosim.experiments.results import (build_rows, load_point_results, point_file, write_json_atomic,
                                            write_tables, FIXED_COLUMNS)
from isac_cosim.experiments.sweep import Sweep


@dataclass
class SweepOutcome:
    """What a call of :func:`run_sweep` did."""

    out: Path
    planned: int
    skipped: int
    ok: int = 0
    failed: int = 0
    wall_s: float = 0.0
    """Wall time of this call."""
    total_wall_s: float = 0.0
    """Wall time of every call that ran points in ``out`` (a resumed sweep adds to it; ``OUT/wall_time.json``)."""
    failures: list[tuple[str, str]] = field(default_factory=list)
    """(run_dir, error) of the points that failed in this call."""
    missing_metrics: list[str] = field(default_factory=list)
    """Named metrics that no finished point's metrics.json holds (a typo, or a metric of a newer version)."""


def accumulate_wall_s(out: Path, wall_s: float) -> float:
    """Add ``wall_s`` to the sweep's wall time kept in ``out/wall_time.json`` and return the total; a call that ran
    nothing (``wall_s`` 0) writes nothing, an unreadable record starts again."""
    f = Path(out) / "wall_time.json"
    try:
        total = float(json.loads(f.read_text())["wall_s"])
    except (OSError, ValueError, KeyError, TypeError):
        total = 0.0
    total += wall_s
    if wall_s:
        write_json_atomic(f, {"wall_s": total})
    return total


def axis_names(sweep: Sweep) -> list[str]:
    names: list[str] = []
    for s in sweep.studies:
        for a in s.axes:
            if a.name not in names:
                names.append(a.name)
    return names


def run_sweep(sweep: Sweep, out: str | Path, *, backend: str = "local", workers: int | None = None,
              resume: bool = False, ray_address: str | None = None,
              on_start: Callable[[int, int], None] | None = None,
              on_point: Callable[[dict, dict], None] | None = None) -> SweepOutcome:
    """Run every point of ``sweep`` not yet finished in ``out`` and write ``out/results.{parquet,csv}``.

    ``on_start(to_run, skipped)`` is called once before the first point, ``on_point(task, result)`` after each.
    Raises UserError if ``out`` holds a sweep and ``resume`` is false (nothing is run then).
    """
    out = Path(out)
    backends.check_backend(backend)
    if (out / "sweep.json").exists() and not resume:
        raise UserError(f"--out {out}: holds a sweep already (sweep.json): pass --resume to continue it, or choose "
                        f"another --out")
    n_workers = max(1, workers or os.cpu_count() or 1)
    out.mkdir(parents=True, exist_ok=True)
    meta = sweep.meta()
    write_json_atomic(out / "sweep.json", {**meta, "point_list": [
        {"point_id": p.point_id, "policy": p.policy, "seed": p.seed, "run_dir": p.run_dir,
         "studies": [{"study": s, "axes": dict(v)} for s, v in p.memberships]} for p in sweep.points]})
    planned = {p.point_id for p in sweep.points}
    results = {pid: r for pid, r in load_point_results(out).items() if pid in planned} if resume else {}
    finished = {pid for pid, r in results.items() if r.get("status") == "ok"}
    todo = [p for p in sweep.points if p.point_id not in finished]
    outcome = SweepOutcome(out, len(sweep.points), len(finished))
    axes = axis_names(sweep)

    def write() -> None:
        rows, metric_cols = build_rows(sweep.points, results, out, sweep.metrics, axes)
        write_tables(out, rows, ["study", *axes, *FIXED_COLUMNS[1:], *metric_cols], meta)

    checked_metrics = False

    def record(task: dict, result: dict) -> None:
        nonlocal checked_metrics
        write_json_atomic(point_file(out, task["point_id"]), result)
        results[task["point_id"]] = result
        write()
        if result.get("status") == "ok":
            outcome.ok += 1
            if sweep.metrics and not checked_metrics:
                checked_metrics = True
                outcome.missing_metrics = [m for m in sweep.metrics if m not in result.get("metrics", {})]
        else:
            outcome.failed += 1
            outcome.failures.append((task["run_dir"], str(result.get("error"))))
        if on_point is not None:
            on_point(task, result)

    write()
    if on_start is not None:
        on_start(len(todo), len(finished))
    tasks = [task_of(p, sweep.record) for p in todo]
    t0 = time.perf_counter()
    if tasks:
        if backend == "ray":
            backends.run_ray(tasks, workers, record, address=ray_address)
        else:
            backends.run_local(tasks, n_workers, record)
    outcome.wall_s = time.perf_counter() - t0
    outcome.total_wall_s = accumulate_wall_s(out, outcome.wall_s if tasks else 0.0)
    return outcome
