"""Benchmark of the MCAP recorder at paper scale (issue 5). Not a test (pytest does not collect it).

    OPENBLAS_NUM_THREADS=1 python tests/recording/bench_recorder.py [--slots N] [--radio served,all,none]
    OPENBLAS_NUM_THREADS=1 python tests/recording/bench_recorder.py --cosim [--duration 60] [--radio served]

Default (no SUMO, a few seconds): synthetic paper-scale records — 300 vehicles (half CAVs), 4 RSUs, K = 64,
T = 10, ~90 vehicles with RUs and ~150 sensed pairs per short-term slot, values drawn fresh every slot (so they
compress like real physics) — are fed to a :class:`Recorder`. It reports the time per short-term slot (the long
slot's share included) and the file size per simulated minute for each ``recording.radio``.

``--cosim`` runs the real co-simulation on ``sumo_scenarios/urban_4lane`` with ``paper.yaml`` (≈300 vehicles
after the 120 s warm-up), alternately without and with recording (``--repeats`` each): it reports the loop's
wall and CPU time per simulated second (warm-up excluded) both ways, the overhead, the time spent inside the
recorder's calls, and the log size per simulated minute. The machine is shared and bursts of other work
distort whole-run times by ±5 %; ``overhead_pct_median_slot_ratio`` (the median over all long-term slots of
the paired ratio of slot times, with/without) is the robust estimate.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__test__ = False

N_VEH = 300
N_RSU = 4
N_RU = 64
T = 10
DT = 0.1
N_ACTIVE = 90
N_PAIRS = 150
N_CAND = 8
N_BC = 4


def _outcome_field(name: str, sinr: np.ndarray, rng: np.random.Generator):
    """A paper-scale RadioOutcome array by field name (pairs ordered by RSU; see ``radio/slot.py``)."""
    p = N_PAIRS
    if name == "sinr":
        return sinr
    if name in ("d_m", "u", "v_r_mps"):
        return rng.uniform(-1, 1, (N_RSU, N_ACTIVE)) * (300 if name == "d_m" else 1)
    if name == "coherent":
        return False
    if name == "pair_rsu":
        return np.sort(rng.integers(0, N_RSU, p))
    if name in ("pair_veh", "n_ru", "G"):
        return rng.integers(0, N_ACTIVE if name == "pair_veh" else 5, p)
    if name == "detected":
        return rng.random(p) < 0.6
    if name in ("rate_bps", "est_valid"):
        return rng.exponential(1e7, N_ACTIVE) if name == "rate_bps" else rng.random(N_ACTIVE) < 0.7
    if name in ("est_xy_m", "est_cov_xy_m2"):
        return rng.normal(0, 1, (N_ACTIVE, 2) if name == "est_xy_m" else (N_ACTIVE, 2, 2))
    if name in ("xy_hat_m", "cov_xy_m2"):
        return rng.normal(0, 1, (p, 2) if name == "xy_hat_m" else (p, 2, 2))
    return rng.exponential(1.0, p)


def synthetic_slots(n_long: int, seed: int = 0):
    """Yield (LongSlotRecord, [T ShortSlotRecord]) at paper scale."""
    from isac_cosim.radio.allocation import Allocation
    from isac_cosim.radio.slot import RadioOutcome
    from isac_cosim.safety import SlotSafety
    from isac_cosim.sim.loop import LongSlotRecord, RunStats, ShortSlotRecord
    from isac_cosim.sim.types import Candidates, Controls, LeaderView
    from isac_cosim.traffic.snapshot import TrafficEvents, TrafficSnapshot

    rng = np.random.default_rng(seed)
    x = rng.uniform(0, 1000, N_VEH)
    lane = rng.integers(0, 4, N_VEH)
    speed = rng.uniform(8, 15, N_VEH)
    stats_keys = list(RunStats().counters())
    for k in range(n_long):
        t0 = 120.0 + k * DT
        first = k // 5  # every 5 slots the oldest vehicle leaves and the one registered 5 slots earlier enters
        index = np.arange(first, first + N_VEH)
        ids = np.array([f"veh{i}" for i in index], dtype=object)
        is_cav = index % 2 == 1
        cav_rows = np.flatnonzero(is_cav)
        n_cav = cav_rows.size
        new = [(int(i), f"veh{i}") for i in index] if k == 0 else []
        if k % 5 == 0:
            new.append((first + N_VEH, f"veh{first + N_VEH}"))
        x = x + speed * DT
        speed = np.clip(speed + rng.normal(0, 0.1, N_VEH), 0, 20)
        lead = np.where(rng.random(N_VEH) < 0.9, rng.integers(0, N_VEH, N_VEH), -1)
        n = N_VEH
        snap = TrafficSnapshot(
            time_s=t0, ids=ids, is_cav=is_cav, vtype=np.where(is_cav, "cav", "hdv").astype(object),
            pos_m=np.column_stack([x, 3.5 * lane + rng.normal(0, 0.1, n), np.zeros(n)]), speed_mps=speed,
            accel_mps2=rng.normal(0, 0.5, n), heading_rad=rng.normal(0, 0.01, n),
            lane_id=np.array([f"E0_{i}" for i in lane], object), lane_index=lane,
            lateral_offset_m=rng.normal(0, 0.1, n), length_m=np.full(n, 4.5), leader_index=lead,
            leader_id=np.where(lead >= 0, ids[lead], ""), gap_m=np.where(lead >= 0, rng.uniform(5, 60, n), np.inf),
            allowed_speed_mps=np.full(n, 13.9), width_m=np.full(n, 1.8), lane_center_m=3.2 * lane + 1.6,
            lane_width_m=np.full(n, 3.2), tls_distance_m=np.full(n, np.inf), tls_state=np.full(n, "", object),
            follower_index=np.full(n, -1), follower_gap_m=np.full(n, np.inf),
            events=TrafficEvents(departed=(ids[-1],) if k % 5 == 0 and k else ()))
        f = lambda n: rng.normal(0, 1, n)  # noqa: E731
        leader = LeaderView(f(n_cav), f(n_cav), f(n_cav), f(n_cav), f(n_cav), f(n_cav),
                            rng.integers(0, 8, n_cav).astype(np.int8))
        cand_rows = np.where(rng.random((n_cav, N_CAND)) < 0.8, rng.integers(0, N_VEH, (n_cav, N_CAND)), -1)
        shape = (n_cav, N_CAND)
        g = lambda: rng.normal(0, 1, shape)  # noqa: E731, B023 - used within the iteration
        cand = Candidates(rows=cand_rows, distance_m=rng.uniform(0, 100, shape), ahead=rng.random(shape) < 0.5,
                          tracked=rng.random(shape) < 0.7, lateral_m=g(), speed_mps=g(), lateral_speed_mps=g(),
                          voi_bits=rng.random(shape), selected=rng.random(shape) < 0.3, age_s=rng.random(shape),
                          ttc_s=rng.uniform(0, 30, shape))
        bc = np.where(rng.random((n_cav, N_BC)) < 0.5, rng.choice(cav_rows, (n_cav, N_BC)), -1)
        controls = Controls(f(n_cav), f(n_cav), rng.random((n_cav, N_BC)) < 0.3)
        long = LongSlotRecord(t0, snap, index, cav_rows, controls, leader, cand, new, bc, rng.random((n_cav, N_BC)))
        active = np.sort(rng.choice(N_VEH, N_ACTIVE, replace=False))
        truth_rows = cav_rows[rng.random(n_cav) < 0.93]
        own_rows = cav_rows[rng.random(n_cav) < 0.9]
        bases = [(rng.uniform(5, 60, r.size), speed[r], speed[r] + rng.normal(0, 1, r.size))
                 for r in (truth_rows, own_rows)]
        shorts = []
        for t in range(T):
            veh = np.repeat(np.arange(N_ACTIVE), 3)
            ru = rng.integers(0, N_RU, veh.size)
            _, keep = np.unique(veh * N_RU + ru, return_index=True)
            alloc = Allocation.from_entries(rng.integers(0, N_RSU, (N_ACTIVE, 2)), veh[keep], ru[keep], N_RU)
            sinr = np.full((N_ACTIVE, N_RU), np.nan)
            sinr[veh[keep], ru[keep]] = rng.exponential(50, keep.size)
            outcome = RadioOutcome(**{f.name: _outcome_field(f.name, sinr, rng)
                                      for f in dataclasses.fields(RadioOutcome)})

            def view(base, t=t):
                """MODEL 7 at sub-slot t from the long slot's gap and speeds (the structure real data have)."""
                gap0, v, v_l = base
                gap = gap0 - (v - v_l) * t * DT / T
                closing = v - v_l
                with np.errstate(divide="ignore"):
                    ttc = np.where(closing > 0, gap / closing, np.inf)
                thr = 1.0 + v / 3.0
                return SlotSafety(ttc, thr, ttc < thr, gap - (2.0 + v), closing)

            req_c = rng.choice(cav_rows, 40)
            shorts.append(ShortSlotRecord(
                t0 + t * DT / T, t, active, alloc, outcome, req_c, rng.integers(0, N_VEH, 40), req_c[:30],
                req_c[30:35], view(bases[0]), truth_rows, view(bases[1]), own_rows, n_cav,
                {key: (int(rng.integers(0, 50)) if key in ("items_requested", "short_slots") else 0)
                 for key in stats_keys}))
        yield long, shorts


def bench_synthetic(n_long: int, radios: list[str], repeats: int = 3) -> list[dict]:
    from isac_cosim.config import load_config
    from isac_cosim.recording import Recorder

    slots = list(synthetic_slots(n_long))
    results = []
    for radio in radios:
        config = load_config(None, [f"recording.radio={radio}"])
        best = None
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as tmp:
                rec = Recorder(Path(tmp), config, {"rsus": [{"id": f"rsu_{i}"} for i in range(N_RSU)]}, DT)
                w0, c0 = time.perf_counter(), time.process_time()
                for long, shorts in slots:
                    rec.on_long_slot(long)
                    for s in shorts:
                        rec.on_short_slot(s)
                rec.close({})
                wall, cpu = time.perf_counter() - w0, time.process_time() - c0
                size = (Path(tmp) / "run.mcap").stat().st_size
            run = {"radio": radio, "us_per_short_slot_wall": wall / (n_long * T) * 1e6,
                   "us_per_short_slot_cpu": cpu / (n_long * T) * 1e6,
                   "mb_per_sim_minute": size / 1e6 / (n_long * DT) * 60.0}
            if best is None or run["us_per_short_slot_wall"] < best["us_per_short_slot_wall"]:
                best = run
        results.append(best)
    return results


class TimedRecorder:
    """Forwards to the recorder and sums the wall time spent in it."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.seconds = 0.0
        self.first = self.last = None

    def on_long_slot(self, record) -> None:
        now = time.perf_counter()
        self.first = self.first or now
        self.last = now
        self.inner.on_long_slot(record)
        self.seconds += time.perf_counter() - now

    def on_short_slot(self, record) -> None:
        now = time.perf_counter()
        self.inner.on_short_slot(record)
        self.seconds += time.perf_counter() - now

    def close(self, metrics: dict) -> None:
        now = time.perf_counter()
        self.inner.close(metrics)
        self.seconds += time.perf_counter() - now


class LoopTimer:
    """Wall and CPU time (all threads) from the first to the last long-term slot (the warm-up excluded)."""

    def __init__(self) -> None:
        self.first = self.last = None
        self.slots = 0
        self.stamps: list[float] = []

    def on_long_slot(self, record) -> None:
        now = (time.perf_counter(), time.process_time())
        self.first = self.first or now
        self.last = now
        self.slots += 1
        self.stamps.append(now[0])

    def on_short_slot(self, record) -> None:
        pass


def _paper_run(duration_s: float, radio: str, decimation: int = 1):
    from isac_cosim import runner
    from isac_cosim.config import load_config

    repo = Path(__file__).resolve().parents[2]
    scenario = repo / "sumo_scenarios" / "urban_4lane"
    config = load_config(scenario / "paper.yaml", [f"recording.radio={radio}",
                                                   f"recording.radio_decimation={decimation}"])
    return runner.prepare(scenario / "urban_4lane.sumocfg", config, None, None, duration_s)


def bench_cosim(duration_s: float, radio: str, repeats: int, decimation: int = 1) -> dict:
    """Loop wall time per simulated second with and without the recorder, alternating; medians over repeats."""
    from isac_cosim import recording, runner

    real = recording.open_recorder
    timed: list[TimedRecorder] = []

    def timed_open(out_dir, prepared, manifest):
        timed.append(TimedRecorder(real(out_dir, prepared, manifest)))
        return timed[-1]

    rows: dict[str, list] = {"off": [], "on": []}
    per_slot: dict[str, list] = {"off": [], "on": []}
    size = sim_s = 0.0
    recording.open_recorder = runner.open_recorder = timed_open  # runner binds the name at import
    try:
        for _ in range(repeats):
            for mode in ("off", "on"):
                clock = LoopTimer()
                with tempfile.TemporaryDirectory() as tmp:
                    metrics = runner.execute(_paper_run(duration_s, radio, decimation), Path(tmp),
                                             record=mode != "off", observers=[clock])
                    if mode != "off":
                        size = sum(p.stat().st_size for p in Path(tmp).glob("run*.mcap"))
                sim_s = (clock.slots - 1) * DT
                rows[mode].append(((clock.last[0] - clock.first[0]) / sim_s, (clock.last[1] - clock.first[1]) / sim_s))
                per_slot[mode].append(np.diff(clock.stamps))
    finally:
        recording.open_recorder = runner.open_recorder = real
    off_wall = statistics.median(r[0] for r in rows["off"])
    on_wall = statistics.median(r[0] for r in rows["on"])
    paired = [100.0 * (b[0] / a[0] - 1.0) for a, b in zip(rows["off"], rows["on"])]
    ratios = np.concatenate([on / off for off, on in zip(per_slot["off"], per_slot["on"])
                             if on.size == off.size])
    medians = [float(100.0 * (np.median(on) / np.median(off) - 1.0))
               for off, on in zip(per_slot["off"], per_slot["on"])]
    inside = statistics.median(t.seconds for t in timed) / (sim_s + DT)
    return {"radio": radio, "radio_decimation": decimation, "sim_seconds": metrics["sim_seconds"],
            "vehicles_seen": metrics["vehicles_seen"],
            "wall_s_per_sim_s_without": off_wall, "wall_s_per_sim_s_with": on_wall,
            "overhead_wall_pct": 100.0 * (on_wall / off_wall - 1.0),
            "overhead_wall_pct_paired": paired,
            "overhead_pct_median_slot_ratio": 100.0 * (float(np.median(ratios)) - 1.0),
            "overhead_pct_median_slot_time": medians,
            "cpu_s_per_sim_s_without": statistics.median(r[1] for r in rows["off"]),
            "cpu_s_per_sim_s_with": statistics.median(r[1] for r in rows["on"]),
            "inside_recorder_s_per_sim_s": inside, "inside_recorder_pct": 100.0 * inside / off_wall,
            "mb_per_sim_minute": size / 1e6 / metrics["sim_seconds"] * 60.0,
            "runs": {k: [[round(a, 4), round(b, 4)] for a, b in v] for k, v in rows.items()}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slots", type=int, default=100, help="long-term slots of the synthetic benchmark")
    ap.add_argument("--radio", default="served,all,none", help="comma-separated recording.radio modes")
    ap.add_argument("--cosim", action="store_true", help="run the paper-scale co-simulation instead")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds for --cosim")
    ap.add_argument("--repeats", type=int, default=3, help="alternating runs without and with recording")
    ap.add_argument("--decimation", type=int, default=1, help="recording.radio_decimation for --cosim")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    radios = args.radio.split(",")
    if args.cosim:
        results = [bench_cosim(args.duration, r, args.repeats, args.decimation) for r in radios]
    else:
        results = bench_synthetic(args.slots, radios)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for r in results:
            print("  ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in r.items()
                            if k != "runs"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
