"""The batched Kalman tracks (``sim/perception/tracking.py``) and the network's tracks
(``sim/perception/network.py``) against closed forms,
batch least squares and Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.sim.perception import tracking
from isac_cosim.sim.perception.network import NetworkTracks


def reference_predict(x, p, dt, jerk_psd):
    """Plain NumPy: F x, F P Fᵀ + Q with Q's 2 × 2 blocks scaled by the spatial density."""
    f = tracking.transition(dt)
    spatial = np.broadcast_to(np.eye(2) * jerk_psd if np.ndim(jerk_psd) == 0 else jerk_psd, (x.shape[0], 2, 2))
    unit = tracking.process_noise(dt, 1.0)
    q = np.einsum("nab,nij->naibj", unit[:, 0::2, 0::2], spatial).reshape(-1, 6, 6)  # state order (x, y) per block
    return np.einsum("nij,nj->ni", f, x), f @ p @ f.transpose(0, 2, 1) + q


def reference_update(x, p, z, h, r):
    """Plain NumPy Joseph-form update through np.linalg.solve."""
    h = np.broadcast_to(h, (x.shape[0],) + h.shape[-2:])
    ht = h.transpose(0, 2, 1)
    s = h @ p @ ht + r
    gain = np.linalg.solve(s, h @ p).transpose(0, 2, 1)
    x_new = x + np.einsum("nim,nm->ni", gain, z - np.einsum("nmj,nj->nm", h, x))
    i_kh = np.eye(6) - gain @ h
    return x_new, i_kh @ p @ i_kh.transpose(0, 2, 1) + gain @ r @ gain.transpose(0, 2, 1)


def _random_tracks(rng, n):
    a = rng.normal(size=(n, 6, 6))
    return rng.normal(size=(n, 6)), a @ a.transpose(0, 2, 1) + 0.1 * np.eye(6)


def test_compiled_prediction_equals_the_numpy_reference():
    rng = np.random.default_rng(11)
    x, p = _random_tracks(rng, 50)
    dt = rng.uniform(0, 2, 50)
    dt[:5] = 0.0
    heading = rng.uniform(-np.pi, np.pi, 50)
    for psd in (0.7, tracking.road_psd(heading, 2.0, 0.05)):
        xp, pp = tracking.predict(x, p, dt, psd)
        xr, pr = reference_predict(x, p, dt, psd)
        np.testing.assert_allclose(xp, xr, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pp, pr, rtol=1e-11, atol=1e-11)
    np.testing.assert_array_equal(tracking.predict(x[:5], p[:5], dt[:5], 0.7)[1], p[:5])


@pytest.mark.parametrize("m", [1, 2, 4, 6])
@pytest.mark.parametrize("shared", [True, False])
def test_compiled_update_equals_the_numpy_reference(m, shared):
    rng = np.random.default_rng(12 + m)
    n = 40
    x, p = _random_tracks(rng, n)
    h = rng.normal(size=(m, 6)) if shared else rng.normal(size=(n, m, 6))
    b = rng.normal(size=(n, m, m))
    r = b @ b.transpose(0, 2, 1) + 0.5 * np.eye(m)
    z = rng.normal(size=(n, m))
    xu, pu = tracking.update(x, p, z, h, r)
    xr, pr = reference_update(x, p, z, h, r)
    np.testing.assert_allclose(xu, xr, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(pu, pr, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(pu, pu.transpose(0, 2, 1))


def test_compiled_radial_speed_updates_equal_sequential_scalar_updates():
    from isac_cosim.sim.perception.network import _radial_speed_updates

    rng = np.random.default_rng(13)
    x, p = _random_tracks(rng, 8)
    track = rng.integers(0, 8, 30)
    rsu = rng.normal(0, 50, (30, 3))
    rsu[:, 2] = 15.0
    vr, var = rng.normal(0, 5, 30), rng.uniform(0.01, 1.0, 30)
    xr, pr = x.copy(), p.copy()
    for d in range(30):  # the reference: one tracking.update_scalar per detection, line of sight from the track
        k = track[d : d + 1]
        los = np.append(xr[k[0], :2], 1.5) - rsu[d]
        los /= np.linalg.norm(los)
        h = np.zeros((1, 6))
        h[0, 2:4] = -los[:2]
        xr[k], pr[k] = tracking.update_scalar(xr[k], pr[k], vr[d : d + 1], h, var[d : d + 1])
    _radial_speed_updates(x, p, track, rsu, 1.5, vr, var)
    np.testing.assert_allclose(x, xr, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(p, pr, rtol=1e-10, atol=1e-10)


def test_prediction_is_constant_acceleration_motion_with_white_jerk_noise():
    x = np.array([[1.0, -2.0, 3.0, 0.5, -0.4, 0.2]])
    p = np.zeros((1, 6, 6))
    dt = np.array([2.0])
    xp, pp = tracking.predict(x, p, dt, jerk_psd=0.7)
    np.testing.assert_allclose(xp[0, :2], x[0, :2] + 2.0 * x[0, 2:4] + 0.5 * 4.0 * x[0, 4:6])
    np.testing.assert_allclose(xp[0, 2:4], x[0, 2:4] + 2.0 * x[0, 4:6])
    np.testing.assert_allclose(pp[0, 0, 0], 0.7 * 2.0**5 / 20)
    np.testing.assert_allclose(pp[0, 4, 4], 0.7 * 2.0)
    np.testing.assert_allclose(pp[0, 0, 1], 0.0, atol=1e-15)
    f = tracking.transition(dt)
    full = f @ np.eye(6)[None] @ f.transpose(0, 2, 1) + tracking.process_noise(dt, 0.7)
    np.testing.assert_allclose(tracking.predict(x, np.eye(6)[None], dt, 0.7)[1], full, atol=1e-12)


def test_white_jerk_noise_matches_monte_carlo():
    """Q of MODEL 7.3's CA model: integrate white jerk of spectral density q over 1 s in fine steps."""
    rng = np.random.default_rng(0)
    q, n, steps = 2.0, 4000, 400
    h = 1.0 / steps
    state = np.zeros((n, 3))
    for _ in range(steps):
        jerk = rng.normal(0.0, np.sqrt(q / h), n)
        state[:, 0] += state[:, 1] * h + 0.5 * state[:, 2] * h * h
        state[:, 1] += state[:, 2] * h
        state[:, 2] += jerk * h
    expect = tracking.process_noise(np.array([1.0]), q)[0][0::2, 0::2]
    np.testing.assert_allclose(np.cov(state.T), expect, rtol=0.1, atol=0.01)


def test_kalman_update_equals_batch_least_squares_for_a_static_state():
    """Many position-velocity measurements of a constant-velocity target, no process noise: the filter's estimate
    equals the weighted least-squares fit of all measurements at once."""
    rng = np.random.default_rng(1)
    truth = np.array([10.0, -5.0, 2.0, 1.0, 0.0, 0.0])
    times = np.arange(0.0, 2.0, 0.1)
    x, p = tracking.initial(np.array([[0.0, 0.0]]), np.eye(2)[None] * 1e6, np.zeros((1, 2)),
                            np.eye(2)[None] * 1e6, 0.0, 1e-12)
    t_prev = 0.0
    rows, zs, ws = [], [], []
    for t in times:
        x, p = tracking.predict(x, p, np.array([t - t_prev]), 1e-12)
        t_prev = t
        pos = truth[:2] + truth[2:4] * t
        z = np.concatenate([pos, truth[2:4]]) + rng.normal(0, [0.5, 0.5, 0.1, 0.1])
        r = np.diag([0.25, 0.25, 0.01, 0.01])[None]
        x, p = tracking.update(x, p, z[None], tracking.H_POSITION_VELOCITY, r)
        rows += [[1, 0, t, 0], [0, 1, 0, t], [0, 0, 1, 0], [0, 0, 0, 1]]
        zs += list(z)
        ws += [1 / 0.25, 1 / 0.25, 1 / 0.01, 1 / 0.01]
    a, w = np.array(rows, float), np.array(ws)
    theta = np.linalg.solve(a.T @ (w[:, None] * a), a.T @ (w * np.array(zs)))
    t_end = times[-1]
    np.testing.assert_allclose(x[0, :2], theta[:2] + theta[2:4] * t_end, atol=1e-4)
    np.testing.assert_allclose(x[0, 2:4], theta[2:4], atol=1e-5)


def test_the_filter_is_consistent_on_simulated_ca_motion():
    """NEES of the position over many independent tracks ≈ its dimension (2) when the model is right."""
    rng = np.random.default_rng(2)
    n, q, dt = 2000, 2.0, 0.1
    truth = np.zeros((n, 6))
    truth[:, 2] = 10.0
    x, p = tracking.initial(truth[:, :2] + rng.normal(0, 0.3, (n, 2)), np.eye(2)[None].repeat(n, 0) * 0.09,
                            None, None, 4.0, 4.0)
    x[:, 2] = 10.0
    for _ in range(50):
        fine = 20
        for _ in range(fine):
            h = dt / fine
            jerk = rng.normal(0.0, np.sqrt(q / h), (n, 2))
            truth[:, 0:2] += truth[:, 2:4] * h + 0.5 * truth[:, 4:6] * h * h
            truth[:, 2:4] += truth[:, 4:6] * h
            truth[:, 4:6] += jerk * h
        x, p = tracking.predict(x, p, np.full(n, dt), q)
        z = truth[:, :2] + rng.normal(0, 0.3, (n, 2))
        x, p = tracking.update(x, p, z, tracking.H_POSITION, np.eye(2)[None].repeat(n, 0) * 0.09)
    err = x[:, :2] - truth[:, :2]
    nees = np.einsum("ni,nij,nj->n", err, np.linalg.inv(p[:, :2, :2]), err)
    assert nees.mean() == pytest.approx(2.0, rel=0.12)
    err_v = x[:, 2:4] - truth[:, 2:4]
    nees_v = np.einsum("ni,nij,nj->n", err_v, np.linalg.inv(p[:, 2:4, 2:4]), err_v)
    assert nees_v.mean() == pytest.approx(2.0, rel=0.15)


def test_scalar_update_equals_the_general_update():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(20, 6, 6))
    p = a @ a.transpose(0, 2, 1) + np.eye(6)
    x, h, z, r = rng.normal(size=(20, 6)), rng.normal(size=(20, 6)), rng.normal(size=20), rng.uniform(0.5, 2, 20)
    x1, p1 = tracking.update(x, p, z[:, None], h[:, None, :], r[:, None, None])
    x2, p2 = tracking.update_scalar(x, p, z, h, r)
    np.testing.assert_allclose(x1, x2, atol=1e-10)
    np.testing.assert_allclose(p1, p2, atol=1e-10)


def test_along_track_projection():
    x = np.array([[3.0, 4.0, 1.0, 0.0, 0.0, 2.0]])
    p = np.diag([1.0, 4.0, 1.0, 1.0, 1.0, 1.0])[None]
    f = tracking.along_track(x, p, np.array([np.pi / 2]))
    assert f["s_m"][0] == pytest.approx(4.0) and f["q_m"][0] == pytest.approx(-3.0)
    assert f["vs_mps"][0] == pytest.approx(0.0, abs=1e-12) and f["aq_mps2"][0] == pytest.approx(0.0, abs=1e-12)
    assert f["as_mps2"][0] == pytest.approx(2.0)
    assert f["s_m_var"][0] == pytest.approx(4.0) and f["q_m_var"][0] == pytest.approx(1.0)


class _Outcome:
    """The fields of a RadioOutcome the network tracks read, for one vehicle sensed by two RSUs."""

    def __init__(self, xy, cov, rsu, vr, var_vr):
        self.est_valid = np.array([True])
        self.est_xy_m = xy[None]
        self.est_cov_xy_m2 = cov[None]
        self.detected = np.array([True, True])
        self.pair_veh = np.array([0, 0])
        self.pair_rsu = np.array(rsu)
        self.vr_hat_mps = np.array(vr)
        self.var_vr_m2ps2 = np.array(var_vr)


def test_network_tracks_recover_the_velocity_from_two_rsus_radial_speeds():
    """A vehicle at 12 m/s along x, 20 m beside the road, sensed every 10 ms by two RSUs at ±60 m: the radial speeds
    v_r = −ℓᵀv of both lines of sight determine the 2-D velocity; the track converges to it, consistently."""
    rng = np.random.default_rng(4)
    rsu = np.array([[-60.0, 0.0, 15.0], [60.0, 0.0, 15.0]])
    tracks = NetworkTracks(jerk_psd=2.0, reset_s=1.0, antenna_height_m=1.5)
    v = np.array([12.0, 0.0])
    errs = []
    for k in range(200):
        t = 0.01 * k
        pos = np.array([-20.0 + 12.0 * t, 20.0])
        los = np.concatenate([pos, [1.5]])[None] - rsu
        los /= np.linalg.norm(los, axis=1, keepdims=True)
        vr = -(los[:, :2] @ v) + rng.normal(0, 0.1, 2)
        cov = np.diag([0.5, 0.5])
        out = _Outcome(pos + rng.normal(0, np.sqrt(0.5), 2), cov, [0, 1], vr, [0.01, 0.01])
        tracks.ingest(t, out, np.array([7]), np.array([4.5]), np.array([1.8]), rsu)
        if k > 100:
            fresh, x, p = tracks.predict(np.array([7]), t, 1.0)
            errs.append((x[0, 2:4] - v, p[0, 2:4, 2:4]))
    err = np.array([e for e, _ in errs])
    assert np.abs(err.mean(axis=0)).max() < 0.1 and np.sqrt((err**2).mean(axis=0)).max() < 0.3
    nees = np.mean([e @ np.linalg.solve(c, e) for e, c in errs])
    assert nees < 4.0, "the covariance is not overconfident"
    fresh, _, _ = tracks.predict(np.array([7, 8]), 2.5, 1.0)
    assert fresh.tolist() == [True, False]
    tracks.forget(np.array([7]))
    assert not tracks.predict(np.array([7]), 2.5, 1.0)[0][0]


@pytest.mark.parametrize("h", [tracking.H_POSITION, tracking.H_POSITION_VELOCITY, np.eye(6), np.eye(6)[[4, 1, 2]]],
                         ids=["position", "position-velocity", "identity", "permuted"])
def test_the_selection_kernel_equals_the_general_kernel_to_the_bit(h):
    """H = rows of I takes the kernel without the products by H's zeros and ones; they are exact, so the result is
    the general kernel's to the bit (the general kernel is forced through an H that is not a selection's shape)."""
    rng = np.random.default_rng(21)
    n, m = 60, h.shape[0]
    x, p = _random_tracks(rng, n)
    z = rng.normal(size=(n, m))
    b = rng.normal(size=(n, m, m))
    r = b @ b.transpose(0, 2, 1) + 0.5 * np.eye(m)
    assert tracking._selected_rows(h[None]) is not None
    fast = tracking.update(x, p, z, h, r)
    general = tracking.update(x, p, z, np.broadcast_to(h, (n, m, 6)), r)  # per-track H: the general kernel
    np.testing.assert_array_equal(fast[0], general[0])
    np.testing.assert_array_equal(fast[1], general[1])
    ref = reference_update(x, p, z, h, r)
    np.testing.assert_allclose(fast[1], ref[1], rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("h", [tracking.H_POSITION, tracking.H_POSITION_VELOCITY, np.eye(6)],
                         ids=["position", "position-velocity", "identity"])
def test_fused_prediction_and_update_equal_the_two_calls_to_the_bit(h):
    rng = np.random.default_rng(22)
    n, m = 40, h.shape[0]
    x, p = _random_tracks(rng, n)
    dt = rng.uniform(0, 1, n)
    z = rng.normal(size=(n, m))
    b = rng.normal(size=(n, m, m))
    r = b @ b.transpose(0, 2, 1) + 0.5 * np.eye(m)
    for psd in (0.7, tracking.road_psd(rng.uniform(-np.pi, np.pi, n), 2.0, 0.05)):
        fused = tracking.predict_update(x, p, dt, psd, z, h, r)
        two = tracking.update(*tracking.predict(x, p, dt, psd), z, h, r)
        np.testing.assert_array_equal(fused[0], two[0])
        np.testing.assert_array_equal(fused[1], two[1])


def test_the_in_place_update_of_store_rows_equals_the_fused_call_to_the_bit():
    rng = np.random.default_rng(23)
    x, p = _random_tracks(rng, 30)
    rows = np.array([7, 3, -1, 12, 0, -1, 29])
    item = rows >= 0
    dt = rng.uniform(0, 1, rows.size)
    z = rng.normal(size=(rows.size, 4))
    b = rng.normal(size=(rows.size, 4, 4))
    r = b @ b.transpose(0, 2, 1) + 0.5 * np.eye(4)
    psd = tracking.road_psd(rng.uniform(-np.pi, np.pi, rows.size), 2.0, 0.05)
    want = tracking.predict_update(x[rows[item]], p[rows[item]], dt[item], psd[item], z[item],
                                   tracking.H_POSITION_VELOCITY, r[item])
    xs, ps = x.copy(), p.copy()
    tracking.predict_update_rows(rows, dt, xs, ps, psd, z, tracking.H_POSITION_VELOCITY, r)
    np.testing.assert_array_equal(xs[rows[item]], want[0])
    np.testing.assert_array_equal(ps[rows[item]], want[1])
    untouched = np.setdiff1d(np.arange(30), rows)
    np.testing.assert_array_equal(xs[untouched], x[untouched])
    assert tracking.is_selection(np.eye(6)[[0, 1]]) and not tracking.is_selection(np.ones((2, 6)))


def test_the_road_density_equals_the_plain_numpy_expression_to_the_bit():
    heading = np.random.default_rng(24).uniform(-np.pi, np.pi, 200)
    c, s = np.cos(heading), np.sin(heading)
    along, lateral = 2.0, 0.05
    m = tracking.road_psd(heading, along, lateral)
    np.testing.assert_array_equal(m[:, 0, 0], along * c * c + lateral * s * s)
    np.testing.assert_array_equal(m[:, 1, 1], along * s * s + lateral * c * c)
    np.testing.assert_array_equal(m[:, 0, 1], (along - lateral) * c * s)
    np.testing.assert_array_equal(m[:, 1, 0], m[:, 0, 1])
    assert tracking.road_psd(0.3, along, lateral).shape == (2, 2)
