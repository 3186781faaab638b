"""MODEL 7 safety metrics on hand-made trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.config import SafetyConfig
from isac_cosim.safety import (
    TTC_CLIP_S,
    SafetyAccumulator,
    evaluate,
    extrapolate_gap_m,
    risk_threshold_s,
    spacing_error_m,
    time_to_collision_s,
)

CFG = SafetyConfig()


def test_ttc_closing_opening_and_contact():
    ttc = time_to_collision_s(np.array([20.0, 20.0, 20.0, 0.0]), np.array([15.0, 10.0, 5.0, 5.0]),
                              np.array([10.0, 10.0, 10.0, 10.0]))
    assert ttc[0] == pytest.approx(4.0)
    assert math.isinf(ttc[1]) and math.isinf(ttc[2]), "TTC = ∞ unless closing (E17/E18)"
    assert ttc[3] == 0.0


def test_threshold_and_errors():
    assert risk_threshold_s(np.array([15.0]), CFG)[0] == pytest.approx(1.0 + 15.0 / 3.0)
    assert spacing_error_m(np.array([20.0]), np.array([10.0]), CFG)[0] == pytest.approx(20.0 - (2.0 + 10.0))
    assert extrapolate_gap_m(np.array([20.0]), np.array([15.0]), np.array([10.0]), 0.5)[0] == pytest.approx(17.5)


def test_cr_ttc_and_tet_on_a_scripted_approach():
    """A CAV at 15 m/s closes on a leader at 10 m/s from 30 m, sampled every δ = 0.01 s for 2 s.

    TTC(t) = (30 − 5t)/5 = 6 − t; threshold = 1 + 15/3 = 6 s, so every closing instance with t > 0 is risky.
    A second CAV without a leader adds exposure only.
    """
    dt = 0.01
    acc = SafetyAccumulator(dt)
    times = np.arange(200) * dt
    for t in times:
        acc.add(evaluate(np.array([30.0 - 5.0 * t]), np.array([15.0]), np.array([10.0]), CFG), n_cavs=2)
    s = acc.summary()
    risky = np.sum(6.0 - times < 6.0)
    assert s["instances"] == 200 and s["closing_instances"] == 200
    assert s["cr_ratio"] == pytest.approx(risky / 200)
    assert s["ttc_mean_s"] == pytest.approx(np.mean(6.0 - times), rel=1e-6)
    assert s["ttc_p05_s"] == pytest.approx(np.percentile(6.0 - times, 5), rel=1e-6)
    exposure_h = 2 * 200 * dt / 3600
    assert s["tet_s_per_veh_h"] == pytest.approx(risky * dt / exposure_h)
    assert s["spacing_error_mean_m"] == pytest.approx(np.mean(np.abs(30 - 5 * times - 17.0)))
    assert s["velocity_error_mean_mps"] == pytest.approx(5.0)


def test_opening_pairs_are_safe_and_large_ttc_is_clipped_in_the_mean():
    acc = SafetyAccumulator(0.01)
    acc.add(evaluate(np.array([50.0, 500.0]), np.array([10.0, 10.1]), np.array([12.0, 10.0]), CFG), n_cavs=2)
    s = acc.summary()
    assert s["cr_ratio"] == 0.0 and s["closing_instances"] == 1
    assert s["ttc_mean_s"] == TTC_CLIP_S
    assert s["ttc_median_s"] == pytest.approx(5000.0, rel=1e-6)
