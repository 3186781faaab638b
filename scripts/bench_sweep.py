"""Benchmark a sweep's throughput with 2 workers against 1 on the same points (issue 15: ≥ 1.8×).

The points are a small grid on tiny (``radio.n_antennas`` × policies × seeds); each round runs the grid with
``--workers 1`` and with ``--workers 2`` (alternating which goes first) through the local backend, each into a fresh
folder, and the ratio of their throughputs (points per wall second) is taken within the round, so this VM's slow
speed drifts do not bias it. Reported: the median over rounds, every round's ratio, and the load average seen
before each run (other processes on a 2-core machine take CPU from the second worker). Each round also measures
the parallelism the machine offers at that moment: the throughput of two CPU-bound processes against one (2.0 on an
idle 2-core machine), and of two plain ``isac-cosim run`` processes of one point against one (the same work
without the sweep machinery): what two processes of this workload can gain on this machine at that moment.

    python scripts/bench_sweep.py [--quick] [--json OUT] [--repeats N] [--points-duration S]
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from isac_cosim.testing import bench
from isac_cosim.threads import pin_threads

pin_threads()

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "sumo_scenarios" / "tiny" / "tiny.sumocfg"


def grid(duration_s: float, antennas: list[int], seeds: int) -> dict:
    return {"name": "bench_sweep", "scenario": str(TINY), "set": {"time.duration_s": duration_s}, "seeds": seeds,
            "policies": ["none", "nearest"], "metrics": ["cr_ratio", "ttc_mean_s"],
            "axes": {"radio.n_antennas": antennas}}


SPIN = "import time\nt = time.perf_counter()\ns = 0\nfor i in range(6_000_000):\n    s += i\n" \
       "print(time.perf_counter() - t)"


def parallelism(cmd: list[str]) -> float:
    """Throughput of two concurrent copies of ``cmd`` relative to one copy alone, measured now."""
    import subprocess

    def wall(n: int) -> float:
        t0 = time.perf_counter()
        procs = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(n)]
        for p in procs:
            p.wait()
        return time.perf_counter() - t0

    one = wall(1)
    return 2.0 * one / wall(2)


def point_command(data: dict, out: Path) -> list[str]:
    """One point of the grid as a plain ``isac-cosim run`` (no sweep machinery): the same work per process."""
    return [sys.executable, "-m", "isac_cosim.cli", "run", data["scenario"], "--policy", "nearest", "--duration",
            str(data["set"]["time.duration_s"]), "--no-record", "--quiet", "--out", str(out)]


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
    ap = bench.parser(__doc__, "4 points of 2 s, one round (CI smoke)")
    bench.add_repeats(ap, "rounds (default 3)")
    ap.add_argument("--points-duration", type=float, default=10.0, help="simulated seconds per point (default 10)")
    bench.add_json(ap)
    args = ap.parse_args(argv)
    data = grid(2.0, [8], 2) if args.quick else grid(args.points_duration, [8, 16, 32], 2)
    repeats = 1 if args.quick else args.repeats
    rounds = []
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "bench.yaml").write_text("# the grid is passed as data\n")
        for i in range(repeats):
            order = (1, 2) if i % 2 == 0 else (2, 1)
            spin = parallelism([sys.executable, "-c", SPIN])
            plain = parallelism(point_command(data, Path(tmp) / f"plain{i}"))
            runs = {w: run_once(data, w, Path(tmp)) for w in order}
            ratio = runs[2]["points_per_s"] / runs[1]["points_per_s"]
            rounds.append({"ratio": ratio, "spin_parallelism": spin, "plain_run_parallelism": plain,
                           "runs": [runs[w] for w in order]})
            print(f"round {i + 1}: 1 worker {runs[1]['wall_s']:.1f} s (load {runs[1]['load_before']:.2f}), "
                  f"2 workers {runs[2]['wall_s']:.1f} s (load {runs[2]['load_before']:.2f}): throughput × "
                  f"{ratio:.2f}; at the same time two spinning processes × {spin:.2f}, two plain runs of one point "
                  f"× {plain:.2f}", flush=True)
    n_points = rounds[0]["runs"][0]["points"]
    result = {"scenario": "tiny", "points": n_points, "point_duration_s": data["set"]["time.duration_s"],
              "repeats": repeats, "cpu_count": os.cpu_count(),
              "throughput_ratio_median": statistics.median(r["ratio"] for r in rounds),
              "throughput_ratios": [r["ratio"] for r in rounds],
              "spin_parallelism_median": statistics.median(r["spin_parallelism"] for r in rounds),
              "plain_run_parallelism_median": statistics.median(r["plain_run_parallelism"] for r in rounds),
              "ratio_to_plain_runs_median": statistics.median(r["ratio"] / r["plain_run_parallelism"] for r in rounds),
              "wall_s_median": {w: statistics.median(x["wall_s"] for r in rounds for x in r["runs"]
                                                     if x["workers"] == w) for w in (1, 2)},
              "load_before_runs": [x["load_before"] for r in rounds for x in r["runs"]],
              "rounds": rounds, "goal": {"throughput_ratio_min": 1.8}}
    print(f"{n_points} points: throughput with 2 workers / 1 worker, median of {repeats}: "
          f"{result['throughput_ratio_median']:.2f} (goal ≥ 1.8); two plain runs of one point against one: × "
          f"{result['plain_run_parallelism_median']:.2f}, two spinning processes: × "
          f"{result['spin_parallelism_median']:.2f}; load averages: "
          + ", ".join(f"{v:.2f}" for v in result["load_before_runs"]))
    bench.write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
