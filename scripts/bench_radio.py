"""Benchmark one full short-term radio slot at paper scale (issue 3; MODEL 5's cost structure).

R = 4 RSUs every 250 m along a 1 km 4-lane road, M = 32, V = 300 vehicles, clusters of the 2 nearest RSUs,
every vehicle asking for K/32 RUs (a fixed 3.84 MHz share, so the RU grid is saturated at every K), angle-MRT
beams steered at noisy predictions (the default ``radio.beam``). For K = 64, 256, 1024 it times, on the same
inputs and in the same run:

* ``slot``: building the slot's SlotGeometry and Beams and ``evaluate_slot`` (the vectorised layer);
* ``alloc``: the round-robin scheduler turning demand into an Allocation (timed separately);
* ``reference``: the plain-loop ``reference_slot``;

and checks that the two implementations agree (max relative difference over all outcome arrays).

    python scripts/bench_radio.py [--quick] [--json OUT] [--ks 64,256,1024]

FLOP estimate: the floating-point operations the vectorised slot performs, counted per array element and
stage (geometry R·V, beam responses and SINR A·R with A active (vehicle, RU) entries, sensing P pairs); the
achieved rate shows how far the slot is from the machine's arithmetic limit (it is bound by per-call overhead).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from isac_cosim.config import RadioConfig
from isac_cosim.radio import SlotGeometry, angle_mrt, evaluate_slot, make_scheduler, pair_geometry, serving_clusters
from isac_cosim.testing import bench
from isac_cosim.testing.radio_reference import reference_slot
from isac_cosim.threads import pin_threads

N_RSUS = 4
N_VEHICLES = 300
N_ANTENNAS = 32
CLUSTER_SIZE = 2
ROAD_M = 1000.0
LANES_Y_M = (1.75, 5.25, 8.75, 12.25)


def scenario(n_ru: int, seed: int = 0) -> dict:
    """Paper-scale inputs for one slot: geometry arrays, clusters, demand, predicted direction cosines."""
    rng = np.random.default_rng(seed)
    rsu = np.array([[125.0 + 250.0 * i, -3.0, 15.0] for i in range(N_RSUS)])
    axis = np.tile([1.0, 0.0, 0.0], (N_RSUS, 1))
    y = np.asarray(LANES_Y_M)[rng.integers(0, len(LANES_Y_M), N_VEHICLES)]
    pos = np.stack([rng.uniform(0.0, ROAD_M, N_VEHICLES), y, np.full(N_VEHICLES, 1.5)], axis=1)
    speed = np.where(y < 7.0, 1.0, -1.0) * rng.uniform(8.0, 30.0, N_VEHICLES)
    vel = np.stack([speed, np.zeros(N_VEHICLES), np.zeros(N_VEHICLES)], axis=1)
    is_cav = rng.random(N_VEHICLES) < 0.5
    geom = SlotGeometry(rsu, axis, pos, vel, is_cav)
    steer = pair_geometry(geom).u + 1e-3 * rng.standard_normal((N_RSUS, N_VEHICLES))
    return dict(rsu=rsu, axis=axis, pos=pos, vel=vel, is_cav=is_cav, steer=np.clip(steer, -1.0, 1.0),
                clusters=serving_clusters(rsu, pos, CLUSTER_SIZE), demand=np.full(N_VEHICLES, max(1, n_ru // 32)))


def max_rel_diff(a: object, b: object) -> float:
    """Largest |a − b| / |b| over every float array of two RadioOutcomes (NaN/inf must coincide)."""
    worst = 0.0
    for f in dataclasses.fields(a):
        x, y = np.asarray(getattr(a, f.name), dtype=np.float64), np.asarray(getattr(b, f.name), dtype=np.float64)
        if x.shape != y.shape or not np.array_equal(np.isfinite(x), np.isfinite(y)):
            return float("inf")
        fin = np.isfinite(y)
        if not np.array_equal(x[~fin], y[~fin], equal_nan=True):
            return float("inf")
        scale = np.maximum(np.abs(y[fin]), 1e-300)
        if f.name in ("xy_hat_m", "est_xy_m"):
            scale = np.maximum(scale, 1.0)
        worst = max(worst, float(np.max(np.abs(x[fin] - y[fin]) / scale, initial=0.0)))
    return worst


def flop_estimate(n_rsu: int, n_veh: int, n_entries: int, n_pairs: int) -> int:
    """Floating-point operations of one vectorised slot (angle-MRT, non-coherent), counted per element.

    A transcendental (sin, sqrt, log, arccos) counts 20, a Gaussian draw 30. Geometry: 25 + sqrt per (R, V) pair;
    beam responses: two sines and ~15 arithmetic per (entry, RSU); SINR: 4 per (entry, RSU) + log per entry;
    sensing: bandwidth, SNR, four CRBs and variances (~40), three draws and sqrts (~150), position and fusion
    (~60 + sqrt) per pair.
    """
    geometry = 45 * n_rsu * n_veh
    responses = 55 * n_entries * n_rsu
    sinr = 4 * n_entries * n_rsu + 25 * n_entries
    sensing = 270 * n_pairs
    return geometry + responses + sinr + sensing


def run_case(n_ru: int, repeats: int, ref_repeats: int) -> dict:
    cfg = RadioConfig(n_resource_units=n_ru, n_antennas=N_ANTENNAS, cluster_size=CLUSTER_SIZE)
    s = scenario(n_ru)
    scheduler = make_scheduler(cfg.scheduler, cfg.ru_pattern)
    alloc_ms, alloc = bench.median_ms(lambda: scheduler.schedule(s["demand"], s["clusters"], N_RSUS, n_ru), repeats)

    rng = np.random.default_rng(7)

    def slot():
        geom = SlotGeometry(s["rsu"], s["axis"], s["pos"], s["vel"], s["is_cav"])
        return evaluate_slot(geom, angle_mrt(s["steer"]), alloc, cfg, rng)

    def reference():
        geom = SlotGeometry(s["rsu"], s["axis"], s["pos"], s["vel"], s["is_cav"])
        return reference_slot(geom, angle_mrt(s["steer"]), alloc, cfg, np.random.default_rng(7))

    slot_ms, _ = bench.median_ms(slot, repeats)
    ref_ms, ref = bench.median_ms(reference, ref_repeats)
    rng = np.random.default_rng(7)
    out = slot()
    flops = flop_estimate(N_RSUS, N_VEHICLES, int(alloc.rho.sum()), int(out.pair_rsu.size))
    return {"K": n_ru, "R": N_RSUS, "M": N_ANTENNAS, "V": N_VEHICLES, "slot_ms_median": slot_ms,
            "reference_slot_ms_median": ref_ms, "speedup": ref_ms / slot_ms, "max_rel_diff": max_rel_diff(out, ref),
            "alloc_ms_median": alloc_ms, "slot_plus_alloc_ms_median": slot_ms + alloc_ms,
            "active_entries": int(alloc.rho.sum()), "sensed_pairs": int(out.pair_rsu.size),
            "flops_per_slot": flops, "gflops_achieved": flops / (slot_ms * 1e6)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="few repeats (a smoke run, timings are rough)")
    parser.add_argument("--json", type=Path, help="write the results as JSON to this file")
    parser.add_argument("--ks", default="64,256,1024", help="comma-separated K values (default 64,256,1024)")
    args = parser.parse_args(argv)
    pin_threads()
    repeats, ref_repeats = (5, 1) if args.quick else (1000, 9)
    cases = [run_case(int(k), repeats, ref_repeats) for k in args.ks.split(",")]
    header = (f"{'K':>5} {'slot ms':>9} {'alloc ms':>9} {'ref ms':>9} {'speedup':>8} {'max rel diff':>13} "
              f"{'entries':>8} {'pairs':>6} {'kFLOP':>7} {'GFLOP/s':>8}")
    print(header)
    for c in cases:
        print(f"{c['K']:>5} {c['slot_ms_median']:>9.3f} {c['alloc_ms_median']:>9.3f} "
              f"{c['reference_slot_ms_median']:>9.1f} {c['speedup']:>8.0f} {c['max_rel_diff']:>13.2e} "
              f"{c['active_entries']:>8} {c['sensed_pairs']:>6} {c['flops_per_slot'] / 1e3:>7.0f} "
              f"{c['gflops_achieved']:>8.3f}")
    bench.write_json(args.json, {"cases": cases}, end="\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
