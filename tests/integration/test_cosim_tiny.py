"""The full co-simulation on the tiny SUMO scenario: determinism and plausibility (needs SUMO)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.policy import make_policy
from isac_cosim import runner
from isac_cosim.config import load_config
from isac_cosim.sim.loop import CoSimulation
from scenario_paths import TINY

pytestmark = pytest.mark.sumo


class Collect:
    def __init__(self):
        self.rows = []

    def on_long_slot(self, rec):
        self.rows.append(("long", rec.time_s, rec.controls.u_mps2.copy(), rec.snapshot.pos_m.copy()))

    def on_short_slot(self, rec):
        self.rows.append(("short", rec.time_s, rec.outcome.rate_bps.copy(), rec.outcome.d_hat_m.copy(),
                          rec.truth.ttc_s.copy(), rec.own.ttc_s.copy()))


def simulate(policy, seed, duration=8.0):
    cfg = load_config(None, [f"seed={seed}"])
    run = runner.prepare(TINY, cfg, policy=policy)
    obs = Collect()
    backend = runner.make_backend(run)
    try:
        sim = CoSimulation(backend, run.rsus, cfg, make_policy(policy, cfg), [obs])
        sim.start()
        metrics = sim.run(duration)
    finally:
        backend.close()
    return metrics, obs.rows


def same(a, b):
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    return a == b


@pytest.mark.parametrize("policy", ["voi", "all"])
def test_cosim_is_deterministic_for_a_seed(policy):
    m1, r1 = simulate(policy, 2)
    m2, r2 = simulate(policy, 2)
    assert m1 == pytest.approx(m2, nan_ok=True)
    assert len(r1) == len(r2) > 0
    assert all(all(same(x, y) for x, y in zip(a, b)) for a, b in zip(r1, r2))
    m3, _ = simulate(policy, 3)
    assert m3 != m1, "another seed gives another run"


def test_sensing_reports_are_delivered_and_physical():
    m, rows = simulate("nearest", 0, duration=10.0)
    assert m["items_delivered"] > 0 and 0 < m["delivery_ratio"] <= 1
    assert 0 < m["detection_ratio"] <= 1
    assert 0 < m["crb_d_mean_m2"] < 10.0 and 0 < m["crb_theta_mean_rad2"] < 1e-3
    assert m["sum_rate_mbps"] > 0


def test_genie_yields_the_lowest_cr():
    """Perfect leader states (acceleration included) beat every information-limited policy on the same traffic."""
    cr = {p: simulate(p, 0, duration=25.0)[0]["cr_ratio"] for p in ("none", "nearest", "voi", "genie")}
    assert cr["genie"] < min(cr[p] for p in ("none", "nearest", "voi")), cr
