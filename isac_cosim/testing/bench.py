"""The harness of the benchmark scripts (``scripts/bench_*.py``, ``scripts/perf_report.py``): benchmark code, not
runtime code, so it lives beside the test references.

Every benchmark has the same frame: ``--quick`` (a smoke run for CI whose numbers mean nothing), ``--repeats``
(timings per figure, the median reported), ``--json OUT`` (the results as indented JSON); one BLAS thread
(:func:`~isac_cosim.threads.pin_threads`, called by the script before it imports NumPy); comparisons made in rounds
(each round runs every contender in turn) with the ratio taken within each round and the median of the per-round
ratios reported, so the slow drifts in speed of a shared machine do not bias it.

* :func:`parser`, :func:`add_repeats`, :func:`add_json`: the common flags, each script adding its own between them;
* :func:`median_ms`: the median wall time of a call; :func:`median_ratio`: the median of per-round ratios;
* :func:`cosim_window_s`: wall seconds per simulated second of ``CoSimulation.run``, the reference of the
  environment and training benchmarks;
* :func:`write_json`: the ``--json`` file.

Nothing here imports NumPy or the simulation at module level.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

JSON_HELP = "write the results here"


def parser(doc: str | None, quick: str) -> argparse.ArgumentParser:
    """The script's parser: its docstring as the description (kept as written) and ``--quick`` with help ``quick``."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help=quick)
    return ap


def add_repeats(ap: argparse.ArgumentParser, help_text: str, default: int = 3) -> None:
    """``--repeats N`` (default 3)."""
    ap.add_argument("--repeats", type=int, default=default, help=help_text)


def add_json(ap: argparse.ArgumentParser, help_text: str = JSON_HELP) -> None:
    """``--json OUT``."""
    ap.add_argument("--json", help=help_text)


def write_json(path: str | Path | None, result: Any, end: str = "") -> None:
    """Write ``result`` as indented JSON (then ``end``) to ``path``; nothing when ``path`` is None (no ``--json``)."""
    if path:
        Path(path).write_text(json.dumps(result, indent=2) + end)


def median_ms(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Median wall time [ms] of ``fn()`` over ``repeats`` calls after one untimed call, and the last result."""
    out = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times), out


def median_ratio(numerators: Sequence[float], denominators: Sequence[float]) -> float:
    """The median over rounds of ``numerators[k] / denominators[k]`` (one round each)."""
    return statistics.median(a / b for a, b in zip(numerators, denominators))


def cosim_window_s(scenario: str | Path, cfg: Any, seconds: float, repeats: int, policy: str = "random") -> list[float]:
    """Wall seconds per simulated second of ``CoSimulation.run`` with ``policy`` on ``scenario`` (built as
    ``isac-cosim run`` builds it, with the scenario's road map), for ``repeats`` windows of ``seconds`` simulated
    seconds after a first window that is discarded (the environment benchmarks discard theirs too)."""
    from agents.policy import make_policy
    from isac_cosim import runner
    from isac_cosim.sim.loop import CoSimulation

    run = runner.prepare(scenario, cfg, policy=policy)
    backend = runner.make_backend(run)
    sim = CoSimulation(backend, run.rsus, cfg, make_policy(policy, cfg), road_map=run.scenario.road_map)
    sim.start()
    sim.run(seconds)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.run(sim.sim_seconds + seconds)
        out.append((time.perf_counter() - t0) / seconds)
    backend.close()
    return out


__all__ = ["JSON_HELP", "add_json", "add_repeats", "cosim_window_s", "median_ms", "median_ratio", "parser",
           "write_json"]
