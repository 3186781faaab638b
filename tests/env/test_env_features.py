"""Observation encodings of the RL environment core (no SUMO)."""

from __future__ import annotations

import numpy as np

from isac_cosim.env.core import voi_feature


def test_voi_feature_is_monotonic_signed_and_bounded_for_heavy_tails():
    bits = np.array([-1e12, -3.0, 0.0, 0.5, 4.0, 56.0, 1.6e4, 1.7e12, np.inf])
    f = voi_feature(bits)
    assert np.all(np.diff(f) > 0)
    assert f[2] == 0.0 and f[1] < 0 < f[3]
    assert np.abs(f).max() < 150.0 and np.abs(f[:-1]).max() < 6.0
    np.testing.assert_allclose(f[4], np.log1p(4.0) / 5.0)
    assert voi_feature(np.array([np.nan]))[0] == 0.0
