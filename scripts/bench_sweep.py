"""Benchmark a sweep's throughput with 2 workers against 1 on the same points (issue 15: ≥ 1.8×).

The points are a small grid on tiny (``radio.n_antennas`` × policies × seeds); each round runs the grid with
``--workers 1`` and with ``--workers 2`` (alternating which goes first) through the local backend, each into a fresh
folder, and the ratio of their throughputs (points per wall second) is taken within the round, so this VM's slow
speed drifts do not bias it. Reported: the median over rounds, every round's ratio, and the load average seen
before each run (other processes on a 2-core machine take CPU from the second worker). Each round also measures
the parallelism the machine offers at that moment: the throughput of two CPU-bound processes against one (2.0 on an
idle 2-core machine); the sweep's efficiency is its ratio divided by that one.

    python scripts/bench_sweep.py [--quick] [--json OUT] [--repeats N] [--points-duration S]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "sumo_scenarios" / "tiny" / "tiny.sumocfg"


def grid(duration_s: float, antennas: list[int], seeds: int) -> dict:
    return {"name": "bench_sweep", "scenario": str(TINY), "set": {"time.duration_s": duration_s}, "seeds": seeds,
            "policies": ["none", "nearest"], "metrics": ["cr_ratio", "ttc_mean_s"],
            "axes": {"radio.n_antennas": antennas}}


SPIN = "import time\nt = time.perf_counter()\ns = 0\nfor i in range(6_000_000):\n    s += i\n" \
       "print(time.perf_counter() - t)"


def cpu_parallelism() -> float:
    """Throughput of two concurrent CPU-bound processes relative to one, measured now."""
    import subprocess

    def spin(n: int) -> float:
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", SPIN], stdout=subprocess.DEVNULL) for _ in range(n)]
        for p in procs:
            p.wait()
        return time.perf_counter() - t0

    one = spin(1)
    return 2.0 * one / spin(2)


def run_once(data: dict, workers: int, tmp: Path) -> dict:
    from isac_cosim.experiments.executor import run_sweep
    from isac_cosim.experiments.sweep import load_sweep

    out = Path(tempfile.mkdtemp(dir=tmp))
    sweep = load_sweep(tmp / "bench.yaml", data, out)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    outcome = run_sweep(sweep, out, workers=workers)
    wall = time.perf_counter() - t0
    if outcome.failed:
        raise SystemExit(f"bench_sweep: {outcome.failed} points failed: {outcome.failures[:1]}")
    return {"workers": workers, "points": outcome.ok, "wall_s": wall, "points_per_s": outcome.ok / wall,
            "load_before": load}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="4 points of 2 s, one round (CI smoke)")
    ap.add_argument("--repeats", type=int, default=3, help="rounds (default 3)")
    ap.add_argument("--points-duration", type=float, default=10.0, help="simulated seconds per point (default 10)")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args(argv)
    data = grid(2.0, [8], 2) if args.quick else grid(args.points_duration, [8, 16, 32], 2)
    repeats = 1 if args.quick else args.repeats
    rounds = []
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "bench.yaml").write_text("# the grid is passed as data\n")
        for i in range(repeats):
            order = (1, 2) if i % 2 == 0 else (2, 1)
            machine = cpu_parallelism()
            runs = {w: run_once(data, w, Path(tmp)) for w in order}
            ratio = runs[2]["points_per_s"] / runs[1]["points_per_s"]
            rounds.append({"ratio": ratio, "machine_parallelism": machine, "runs": [runs[w] for w in order]})
            print(f"round {i + 1}: 1 worker {runs[1]['wall_s']:.1f} s (load {runs[1]['load_before']:.2f}), "
                  f"2 workers {runs[2]['wall_s']:.1f} s (load {runs[2]['load_before']:.2f}): throughput × "
                  f"{ratio:.2f}; two spinning processes × {machine:.2f} at the same time", flush=True)
    n_points = rounds[0]["runs"][0]["points"]
    result = {"scenario": "tiny", "points": n_points, "point_duration_s": data["set"]["time.duration_s"],
              "repeats": repeats, "cpu_count": os.cpu_count(),
              "throughput_ratio_median": statistics.median(r["ratio"] for r in rounds),
              "throughput_ratios": [r["ratio"] for r in rounds],
              "machine_parallelism_median": statistics.median(r["machine_parallelism"] for r in rounds),
              "efficiency_median": statistics.median(r["ratio"] / r["machine_parallelism"] for r in rounds),
              "wall_s_median": {w: statistics.median(x["wall_s"] for r in rounds for x in r["runs"]
                                                     if x["workers"] == w) for w in (1, 2)},
              "load_before_runs": [x["load_before"] for r in rounds for x in r["runs"]],
              "rounds": rounds, "goal": {"throughput_ratio_min": 1.8}}
    print(f"{n_points} points: throughput with 2 workers / 1 worker, median of {repeats}: "
          f"{result['throughput_ratio_median']:.2f} (goal ≥ 1.8); the machine offered × "
          f"{result['machine_parallelism_median']:.2f} (two spinning processes against one); load averages: "
          + ", ".join(f"{v:.2f}" for v in result["load_before_runs"]))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
