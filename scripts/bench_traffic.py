"""Benchmark the traffic layer: a SUMO step with snapshot and CAV actuation vs SUMO's bare simulationStep.

Both loops run in this process, one after the other, on the same scenario, seed and SUMO options (sublane
model included), after the same warm-up, so the ratio compares like with like. The issue's goal: at about 300
vehicles a step (snapshot plus CAV actuation) costs at most 2.5× the bare ``simulationStep``.

    python scripts/bench_traffic.py [--quick] [--steps N] [--json OUT]
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

from isac_cosim.testing import bench
from isac_cosim.threads import pin_threads

pin_threads()

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
URBAN = REPO / "sumo_scenarios" / "urban_4lane" / "urban_4lane.sumocfg"


def main(argv: list[str] | None = None) -> int:
    ap = bench.parser(__doc__, "fewer steps and a shorter warm-up (CI smoke)")
    ap.add_argument("--steps", type=int, default=600, help="timed steps per loop (default 600)")
    ap.add_argument("--warmup", type=float, default=150.0, help="simulated seconds before timing (default 150)")
    bench.add_json(ap)
    args = ap.parse_args(argv)
    steps, warm = (60, 30.0) if args.quick else (args.steps, args.warmup)

    import libsumo

    from isac_cosim.config import Config
    from isac_cosim.runner import make_backend, prepare
    from isac_cosim.traffic.kinematics import CavDynamics

    config = Config()
    run = prepare(URBAN, config)
    backend = make_backend(run)
    backend.warmup_s = warm
    cmd = backend.command()

    libsumo.start(cmd)
    for _ in range(int(warm / run.long_slot_s)):
        libsumo.simulationStep()
    bare = []
    for _ in range(steps):
        t0 = time.perf_counter()
        libsumo.simulationStep()
        bare.append(time.perf_counter() - t0)
    n_bare = libsumo.vehicle.getIDCount()
    libsumo.close()

    dyn = CavDynamics(config.traffic.dynamics)
    snap = backend.start()
    full, vehicles = [], []
    for _ in range(steps):
        t0 = time.perf_counter()
        cav = np.flatnonzero(snap.is_cav)
        ids = snap.ids[cav].tolist()
        _, v_end, dq = dyn.advance(ids, snap.speed_mps[cav], snap.lateral_offset_m[cav], snap.accel_mps2[cav],
                                   np.full(cav.size, 0.5), np.zeros(cav.size), run.long_slot_s, 10)
        backend.apply(ids, v_end, dq)
        snap = backend.step()
        full.append(time.perf_counter() - t0)
        vehicles.append(snap.n_vehicles)
    backend.close()

    bare_ms = statistics.median(bare) * 1e3
    full_ms = statistics.median(full) * 1e3
    result = {"vehicles_median": statistics.median(vehicles), "vehicles_bare": n_bare, "steps": steps,
              "bare_step_ms_median": bare_ms, "step_with_snapshot_and_actuation_ms_median": full_ms,
              "ratio": full_ms / bare_ms, "goal_ratio": 2.5, "lateral_resolution_m": backend.lateral_resolution_m}
    print(f"vehicles in network (median)        {result['vehicles_median']:.0f}")
    print(f"bare simulationStep                 {bare_ms:7.3f} ms (median of {steps})")
    print(f"step + snapshot + CAV actuation     {full_ms:7.3f} ms (median of {steps})")
    print(f"ratio                               {result['ratio']:7.2f}  (goal ≤ 2.5)")
    bench.write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
