"""Run sweep points (a validated sweep, or the policies × seeds of ``isac-cosim evaluate``): skip what a previous
run finished (``--resume``, :func:`finished_result`), run the rest on a backend (``backends``: local child processes
or Ray), record each point as it finishes (its point file, atomically) and go on past failed points.

:func:`run_points` is that executor; :func:`run_sweep` adds the sweep's files (``sweep.json``, the tables after
every point, ``wall_time.json``), ``evaluate`` its paired tables at the end.
"""

from __future__ import annotations

import functools
import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from isac_cosim.config import load_config, to_dict
from isac_cosim.errors import UserError
from isac_cosim.experiments import backends
from isac_cosim.experiments.point import task_of
from isac_cosim.experiments.results import (
    FIXED_COLUMNS,
    build_rows,
    load_point_results,
    point_file,
    write_json_atomic,
    write_tables,
)
from isac_cosim.experiments.sweep import Point, Sweep
from isac_cosim.files import sha256_of
from isac_cosim.jsonio import json_safe

OnPoint = Callable[[dict, dict], None]
"""Called with (task, result) after each point that ran."""


@dataclass
class SweepOutcome:
    """What a call of :func:`run_points` (of a sweep or an evaluation) did."""

    out: Path
    planned: int
    skipped: int
    ok: int = 0
    failed: int = 0
    wall_s: float = 0.0
    """Wall time of this call."""
    total_wall_s: float = 0.0
    """Wall time of every call that ran points in ``out`` (a resumed sweep adds to it; ``OUT/wall_time.json``; a
    sweep's only)."""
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
    """The names of every axis of the sweep's studies, each once, in order of first appearance (the results
    table's axis columns)."""
    names: list[str] = []
    for s in sweep.studies:
        for a in s.axes:
            if a.name not in names:
                names.append(a.name)
    return names


def run_sweep(sweep: Sweep, out: str | Path, *, backend: str = "local", workers: int | None = None,
              resume: bool = False, ray_address: str | None = None,
              on_start: Callable[[int, int], None] | None = None,
              on_point: OnPoint | None = None) -> SweepOutcome:
    """Run every point of ``sweep`` not yet finished in ``out`` and write ``out/results.{parquet,csv}``.

    ``on_start(to_run, skipped)`` is called once before the first point, ``on_point(task, result)`` after each.
    Raises UserError if ``out`` holds a sweep and ``resume`` is false (nothing is run then).
    """
    out = Path(out)
    backends.check_backend(backend)
    if (out / "sweep.json").exists() and not resume:
        raise UserError(f"--out {out}: holds a sweep already (sweep.json): pass --resume to continue it, or choose "
                        f"another --out")
    out.mkdir(parents=True, exist_ok=True)
    meta = sweep.meta()
    write_json_atomic(out / "sweep.json", {**meta, "point_list": [
        {"point_id": p.point_id, "policy": p.policy, "seed": p.seed, "run_dir": p.run_dir,
         "studies": [{"study": s, "axes": dict(v)} for s, v in p.memberships]} for p in sweep.points]})
    axes = axis_names(sweep)

    def write(results: dict[str, dict]) -> None:
        rows, metric_cols = build_rows(sweep.points, results, out, sweep.metrics, axes)
        write_tables(out, rows, ["study", *axes, *FIXED_COLUMNS[1:], *metric_cols], meta)

    missing: list[str] | None = None

    def arrived(task: dict, result: dict) -> None:
        nonlocal missing
        if missing is None and sweep.metrics and result.get("status") == "ok":
            missing = [m for m in sweep.metrics if m not in result.get("metrics", {})]
        if on_point is not None:
            on_point(task, result)

    outcome, _ = run_points(sweep.points, out, record=sweep.record, command="sweep", backend=backend,
                            workers=workers, resume=resume, ray_address=ray_address, on_start=on_start,
                            on_point=arrived, on_record=write)
    outcome.missing_metrics = missing or []
    ran = outcome.planned > outcome.skipped
    outcome.total_wall_s = accumulate_wall_s(out, outcome.wall_s if ran else 0.0)
    return outcome


def run_points(points: Sequence[Point], out: Path, *, record: bool, command: str, backend: str = "local",
               workers: int | None = None, resume: bool = False, ray_address: str | None = None,
               on_start: Callable[[int, int], None] | None = None, on_point: OnPoint | None = None,
               on_record: Callable[[dict[str, dict]], None] | None = None) -> tuple[SweepOutcome, dict[str, dict]]:
    """Run every point not yet finished in ``out`` on ``backend`` (``workers`` at once); returns the outcome and
    {point_id: result} of every point with a result (reused or run now).

    The one resume rule is :func:`finished_result`, the one failure rule :func:`~isac_cosim.experiments.point.
    execute_point`'s: a failed point is a result with ``status: failed`` and its error, the others go on.
    Each result goes to ``OUT/points/<point_id>.json`` as it arrives, then ``on_record(results)`` (a sweep writes its
    tables there) and ``on_point(task, result)``; ``on_start(to_run, skipped)`` is called once before.
    ``command`` heads each run's command line in its manifest (``sweep``, ``evaluate``).
    """
    backends.check_backend(backend)
    out.mkdir(parents=True, exist_ok=True)
    results = _resumed_results(points, out) if resume else {}
    todo = [p for p in points if results.get(p.point_id, {}).get("status") != "ok"]
    outcome = SweepOutcome(out, len(points), len(points) - len(todo))

    def arrived(task: dict, result: dict) -> None:
        write_json_atomic(point_file(out, task["point_id"]), result)
        results[task["point_id"]] = result
        if on_record is not None:
            on_record(results)
        if result.get("status") == "ok":
            outcome.ok += 1
        else:
            outcome.failed += 1
            outcome.failures.append((task["run_dir"], str(result.get("error"))))
        if on_point is not None:
            on_point(task, result)

    if on_record is not None:
        on_record(results)
    if on_start is not None:
        on_start(len(todo), outcome.skipped)
    tasks = [task_of(p, record, command) for p in todo]
    t0 = time.perf_counter()
    if tasks and backend == "ray":
        backends.run_ray(tasks, workers, arrived, address=ray_address)
    elif tasks:
        backends.run_local(tasks, max(1, workers or os.cpu_count() or 1), arrived)
    outcome.wall_s = time.perf_counter() - t0
    return outcome, results


def _resumed_results(points: Sequence[Point], out: Path) -> dict[str, dict]:
    """{point_id: result} of the planned points that finished before (:func:`finished_result`) or failed (shown
    until they run again); an ``ok`` point file that the run directory contradicts is left out. A result read from
    a run directory alone is written to its point file, so every finished point has one."""
    recorded = load_point_results(out)
    results: dict[str, dict] = {}
    for p in points:
        old = recorded.get(p.point_id)
        result = finished_result(p, old)
        if result is not None and result is not old:
            write_json_atomic(point_file(out, p.point_id), result)
        if result is None and old is not None and old.get("status") != "ok":
            result = old
        if result is not None:
            results[p.point_id] = result
    return results


def finished_result(point: Point, recorded: dict | None) -> dict | None:
    """The result of an earlier run of exactly ``point``, or None when it must run (again): the resume rule of
    ``sweep --resume`` and ``evaluate --resume``.

    Where the point's run directory holds a ``metrics.json``, that run is the evidence (:func:`finished_run`:
    finished, same policy, seed, duration, resolved configuration and input files); its point file's result is
    returned, or one built from ``metrics.json`` (a run from before point files were written, or recorded under
    another id since a key was added to the schema). Without a run directory (a sweep whose ``runs/`` was not kept,
    e.g. committed point files) the point file decides: ``status: ok`` under this ``point_id``, the hash of the
    scenario, demand, resolved configuration, policy and duration. Changed code and a changed checkpoint file are
    not detected: start a new ``--out`` after changing either."""
    ok = recorded is not None and recorded.get("status") == "ok"
    if not (Path(point.run_dir) / "metrics.json").is_file():
        return recorded if ok else None
    metrics = finished_run(point)
    if metrics is None:
        return None
    if ok:
        return recorded
    return {"point_id": point.point_id, "status": "ok", "error": None, "metrics": json_safe(metrics),
            "wall_s": metrics.get("wall_seconds"), "host": None}


def finished_run(point: Point) -> dict | None:
    """The metrics in ``point.run_dir`` if that run finished (no ``error``, not ``interrupted``) with the point's
    policy, seed and duration, its resolved configuration (``config.yaml`` read through the loader, so a key added
    to the schema since then counts as its default) and its input files (SHA-256 in the manifest, the point's
    demand files among them); else None."""
    d = Path(point.run_dir)
    try:
        metrics = json.loads((d / "metrics.json").read_text())
        man = json.loads((d / "manifest.json").read_text())
        cfg = to_dict(load_config(d / "config.yaml"))
    except (OSError, ValueError, UserError):
        return None
    if metrics.get("interrupted") or metrics.get("error") or metrics.get("policy") != point.policy \
            or metrics.get("seed") != point.seed or man.get("duration_s") != expected_duration_s(point):
        return None
    if json.loads(json.dumps(cfg)) != json.loads(json.dumps(point.config)):
        return None
    inputs = man.get("inputs", {})
    try:
        if any(_sha256(f, *_stamp(f)) != h for f, h in inputs.items()):
            return None
    except OSError:
        return None
    if point.route_files and not all(any(Path(f).resolve() == Path(r).resolve() for f in inputs)
                                     for r in point.route_files):
        return None
    return metrics


def expected_duration_s(point: Point) -> float | None:
    """The simulated seconds a run of ``point`` lasts (its manifest's ``duration_s``): the point's override, else
    the configuration's ``time.duration_s``, else what ``runner.prepare`` derives from the scenario's end."""
    if point.duration_s is not None:
        return point.duration_s
    configured = point.config.get("time", {}).get("duration_s")
    if configured is not None:
        return configured
    unseeded = {k: v for k, v in point.config.items() if k != "seed"}  # the duration does not depend on the seed
    return _scenario_duration_s(point.scenario, point.route_files, json.dumps(unseeded, sort_keys=True, default=str))


@functools.lru_cache(maxsize=64)
def _scenario_duration_s(scenario: str, route_files: tuple[str, ...] | None, config_json: str) -> float | None:
    from isac_cosim import runner  # runner loads the simulation stack: only for a point without any duration

    cfg = load_config(None, extra=json.loads(config_json))
    return runner.prepare(scenario, cfg, list(route_files) if route_files else None).duration_s


def _stamp(path: str) -> tuple[int, int]:
    st = os.stat(path)
    return st.st_mtime_ns, st.st_size


@functools.lru_cache(maxsize=1024)
def _sha256(path: str, mtime_ns: int, size_bytes: int) -> str:
    """SHA-256 of a file, computed once per (path, modification time, size): a sweep's points share their inputs."""
    return sha256_of(Path(path))
