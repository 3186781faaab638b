"""Observation encodings of the RL environment core (no SUMO)."""

from __future__ import annotations

import numpy as np

from isac_cosim.config import load_config
from isac_cosim.env.core import voi_feature


def test_voi_feature_is_monotonic_signed_and_bounded_for_heavy_tails():
    bits = np.array([-1e12, -3.0, 0.0, 0.5, 4.0, 56.0, 1.6e4, 1.7e12, np.inf])
    f = voi_feature(bits)
    assert np.all(np.diff(f) > 0)
    assert f[2] == 0.0 and f[1] < 0 < f[3]
    assert np.abs(f).max() < 150.0 and np.abs(f[:-1]).max() < 6.0
    np.testing.assert_allclose(f[4], np.log1p(4.0) / 5.0)
    assert voi_feature(np.array([np.nan]))[0] == 0.0


def test_cav_slot_estimate_counts_the_cavs_of_the_demand():
    """tiny.rou.xml: 8 CAVs (vType 'cav', isac.role CAV) depart at 1, 3, …, 15 s; the estimate is ⌈1.1·expected⌉ + 4
    of the CAVs departing before the episode's horizon (warm-up + duration)."""
    import math

    from isac_cosim.env.core import estimate_cav_slots
    from isac_cosim.traffic.setup import prepare
    from scenario_paths import TINY

    cfg = load_config(None, ["time.warmup_s=0"])
    for duration, departed in ((30.0, 8), (6.0, 3), (0.5, 0)):
        run = prepare(TINY, cfg, duration_s=duration)
        assert estimate_cav_slots(run) == max(1, math.ceil(1.1 * departed) + 4), duration
