"""Profile the paper-scale co-simulation: per-component cost from its own timers, and optionally a cProfile listing.

urban_4lane at high density (V ≈ 350) with ``paper.yaml``, as ``bench_cosim.py`` builds it; after the warm-up and 1 s
of unmeasured slots (JIT compilation, first allocations), ``--seconds`` simulated seconds are measured. Prints the
wall milliseconds per simulated second of the whole loop and of each component (``sim.timers``). For an A/B of two
code trees, run it from each tree in turn (``PYTHONPATH=TREE python TREE/scripts/profile_cosim.py``), alternating, and
compare the per-round ratios (how issue 22's before/after table in the README was measured).

    python scripts/profile_cosim.py [--policy voi] [--seconds 20] [--profile [--sort tottime|cumulative]]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

from isac_cosim.threads import pin_threads

pin_threads()
sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_cosim  # noqa: E402  (the paper-scale setup: one implementation)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default="voi", help="baseline policy (default voi)")
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds measured (default 20)")
    ap.add_argument("--profile", action="store_true", help="also print a cProfile listing of the measured slots")
    ap.add_argument("--sort", default="tottime", choices=("tottime", "cumulative"), help="cProfile order")
    ap.add_argument("--rows", type=int, default=60, help="cProfile rows printed (default 60)")
    args = ap.parse_args(argv)
    from agents.policy import make_policy
    from isac_cosim import runner
    from isac_cosim.sim.loop import CoSimulation

    run = bench_cosim._setup(bench_cosim.DEMANDS[300][0], bench_cosim.DEMANDS[300][1], args.seconds,
                             policy=args.policy)
    backend = runner.make_backend(run)
    sim = CoSimulation(backend, run.rsus, run.config, make_policy(run.policy_name, run.config), [],
                       run.scenario.road_map)
    sim.start()
    for _ in range(int(round(1.0 / sim.long_slot_s))):
        sim.step()
    sim.timers.seconds.clear()
    n0, n = sim.long_slots, int(round(args.seconds / sim.long_slot_s))
    prof = cProfile.Profile() if args.profile else None
    if prof is not None:
        prof.enable()
    t0 = time.perf_counter()
    while sim.long_slots - n0 < n and sim.step():
        pass
    wall = time.perf_counter() - t0
    if prof is not None:
        prof.disable()
        pstats.Stats(prof).sort_stats(args.sort).print_stats(args.rows)
    backend.close()
    seconds = (sim.long_slots - n0) * sim.long_slot_s
    comps = {k: v / seconds * 1e3 for k, v in sim.timers.seconds.items()}
    print(f"{args.policy}, {seconds:g} s measured: whole loop {wall / seconds * 1e3:.1f} ms per simulated second"
          + (" (profiled)" if prof is not None else ""))
    print("components [ms/s]: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(comps.items(), key=lambda kv: -kv[1])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
