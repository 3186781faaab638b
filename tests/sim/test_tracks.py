"""The network's track filter (perception.NetworkTracks): matches a matrix Kalman filter and tracks a manoeuvre."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.sim.perception import TRACK_INIT_ACCEL_VAR, TRACK_INIT_SPEED_VAR, TRACK_JERK_PSD, NetworkTracks


def matrix_kf(times, s_meas, s_var, v_meas, v_var):
    """Textbook constant-acceleration Kalman filter, one vehicle, matrices."""
    x = np.array([s_meas[0], v_meas[0] if np.isfinite(v_var[0]) else 0.0, 0.0])
    p = np.diag([s_var[0], v_var[0] if np.isfinite(v_var[0]) else TRACK_INIT_SPEED_VAR, TRACK_INIT_ACCEL_VAR])
    out = [x.copy()]
    for k in range(1, len(times)):
        dt = times[k] - times[k - 1]
        f = np.array([[1, dt, dt**2 / 2], [0, 1, dt], [0, 0, 1]])
        q = TRACK_JERK_PSD * np.array([[dt**5 / 20, dt**4 / 8, dt**3 / 6], [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                                       [dt**3 / 6, dt**2 / 2, dt]])
        x, p = f @ x, f @ p @ f.T + q
        for comp, z, r in ((0, s_meas[k], s_var[k]), (1, v_meas[k], v_var[k])):
            if not np.isfinite(r):
                continue
            h = np.zeros(3)
            h[comp] = 1.0
            gain = p @ h / (h @ p @ h + r)
            x = x + gain * (z - h @ x)
            p = p - np.outer(gain, h @ p)
        out.append(x.copy())
    return np.array(out)


def feed(tracks, times, s_meas, s_var, v_meas, v_var, heading=0.3):
    c, s = np.cos(heading), np.sin(heading)
    states = []
    for k, t in enumerate(times):
        xy = np.array([[s_meas[k] * c, s_meas[k] * s]])
        cov = np.array([[[s_var[k] * c * c, s_var[k] * c * s], [s_var[k] * c * s, s_var[k] * s * s]]])
        tracks.update(np.array([3]), t, xy, cov, np.array([heading]), np.array([v_meas[k]]), np.array([v_var[k]]))
        _, est = tracks.lookup(np.array([3]))
        states.append((est.speed_mps[0], est.accel_mps2[0]))
    return np.array(states)


def test_packed_filter_equals_the_matrix_filter():
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.01, 0.05, 60))
    s = 10 + 12 * times + 0.5 * times**2 + rng.normal(0, 0.4, times.size)
    v = 12 + times + rng.normal(0, 1.0, times.size)
    v_var = np.where(rng.random(times.size) < 0.5, 1.0, np.inf)
    got = feed(NetworkTracks(), times, s, np.full(times.size, 0.16), v, v_var)
    want = matrix_kf(times, s, np.full(times.size, 0.16), v, v_var)
    np.testing.assert_allclose(got[:, 0], want[:, 1], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(got[:, 1], want[:, 2], rtol=1e-10, atol=1e-10)


def test_filter_follows_a_braking_vehicle():
    """A car at 14 m/s brakes at 2 m/s² from t = 1 s; positions (σ 0.4 m) and radial speeds (σ 1 m/s) at 50 Hz."""
    rng = np.random.default_rng(1)
    times = np.arange(0, 3, 0.02)
    accel = np.where(times > 1.0, -2.0, 0.0)
    speed = 14 + np.cumsum(accel) * 0.02
    pos = np.cumsum(speed) * 0.02
    est = feed(NetworkTracks(), times, pos + rng.normal(0, 0.4, times.size), np.full(times.size, 0.16),
               speed + rng.normal(0, 1.0, times.size), np.full(times.size, 1.0))
    late = times > 2.0
    assert np.abs(est[late, 0] - speed[late]).mean() < 0.3
    assert est[late, 1].mean() == pytest.approx(-2.0, abs=0.6)


def test_a_stale_track_restarts():
    tracks = NetworkTracks()
    tracks.update(np.array([0]), 0.0, np.array([[0.0, 0.0]]), np.eye(2)[None] * 0.1, np.array([0.0]),
                  np.array([10.0]), np.array([0.5]))
    tracks.update(np.array([0]), 5.0, np.array([[500.0, 0.0]]), np.eye(2)[None] * 0.1, np.array([0.0]),
                  np.array([3.0]), np.array([0.5]))
    found, est = tracks.lookup(np.array([0, 1]))
    assert list(found) == [True, False]
    assert est.speed_mps[0] == pytest.approx(3.0) and est.accel_mps2[0] == 0.0
