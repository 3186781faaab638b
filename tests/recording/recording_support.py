"""Helpers of the recording tests: fake-backend runs (fast, no SUMO) and SUMO runs through the CLI."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "sumo_scenarios" / "tiny" / "tiny.sumocfg"
URBAN = REPO / "sumo_scenarios" / "urban_4lane" / "urban_4lane.sumocfg"
CLI = [sys.executable, "-m", "isac_cosim.cli"]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}


def fake_vehicles(n: int = 16, seed: int = 0):
    """n vehicles on 3 lanes, alternating CAV/HDV, departing over the first seconds at staggered speeds."""
    from isac_cosim.traffic.fake import FakeVehicle

    rng = np.random.default_rng(seed)
    return [FakeVehicle(f"veh{i:02d}", is_cav=bool(i % 2), depart_s=round(0.3 * i, 1), lane=i % 3,
                        speed_mps=float(rng.uniform(8.0, 14.0)), desired_speed_mps=float(rng.uniform(10.0, 16.0)))
            for i in range(n)]


def fake_rsus():
    from isac_cosim.traffic.rsus import RsuSite

    return [RsuSite(f"rsu_{i}", np.array([x, -4.0, 15.0]), np.array([1.0, 0.0, 0.0]), "test")
            for i, x in enumerate((120.0, 360.0))]


def fake_config(*overrides: str):
    from isac_cosim.config import load_config

    return load_config(None, ["radio.n_resource_units=16", *overrides])


def fake_run(out_dir: Path, policy: str = "nearest", duration_s: float = 4.0, overrides: tuple[str, ...] = (),
             n_vehicles: int = 16):
    """A CoSimulation on the fake backend, recorded into ``out_dir``; returns (summary, recorder paths)."""
    from agents.policy import make_policy
    from isac_cosim.recording import Recorder
    from isac_cosim.sim.loop import CoSimulation
    from isac_cosim.traffic.fake import FakeBackend

    config = fake_config(*overrides)
    rsus = fake_rsus()
    manifest = {"policy": policy, "seed": config.seed, "long_slot_s": 0.1,
                "rsus": [{"id": s.rsu_id, "pos_m": s.pos_m.tolist(), "axis": s.axis.tolist()} for s in rsus]}
    out_dir.mkdir(parents=True, exist_ok=True)
    with Recorder(out_dir, config, manifest, 0.1) as rec:
        sim = CoSimulation(FakeBackend(fake_vehicles(n_vehicles), road_m=500.0, n_lanes=3), rsus, config,
                           make_policy(policy, config), [rec])
        summary = sim.run(duration_s)
        summary.update(policy=policy, seed=config.seed)
        rec.close(dict(summary, interrupted=False))
    return summary, rec.paths


def cli(*args: str, check: bool = True, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``isac-cosim ARGS`` in a subprocess (text output)."""
    proc = subprocess.run([*CLI, *args], env=ENV, cwd=REPO, capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f"isac-cosim {' '.join(args)} exited {proc.returncode}:\n{proc.stderr[-2000:]}")
    return proc


def same_metrics(replayed: dict, expected: dict, skip: tuple[str, ...] = ("wall_seconds", "interrupted")) -> list:
    """Keys whose values differ (NaN/None both mean undefined, as in metrics.json)."""
    import math

    def norm(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    return [(k, replayed.get(k, "<missing>"), v) for k, v in expected.items()
            if k not in skip and norm(replayed.get(k, "<missing>")) != norm(v)]
