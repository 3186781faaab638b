"""Batched 2-D Kalman tracks with constant acceleration (MODEL 7.3): the filter behind every track of the project.

A track holds the state x = (x, y, ẋ, ẏ, ẍ, ÿ) in network coordinates and its covariance P (6 × 6). Motion between
updates is constant acceleration driven by white jerk of spectral density q per axis, so over dt

    F = [[I, dt·I, ½dt²·I], [0, I, dt·I], [0, 0, I]],
    Q = q·[[dt⁵/20, dt⁴/8, dt³/6], [dt⁴/8, dt³/3, dt²/2], [dt³/6, dt²/2, dt]] ⊗ I₂.

Road-constrained motion (:func:`road_psd`): along the direction ψ of the road the jerk density is q, across it
a much smaller q_lat, so a track's lateral velocity stays near zero unless the measurements insist (vehicles drift
across lanes slowly); ψ comes from the map (``traffic/roadmap.py``), not from the vehicle.

Every function works on n tracks at once (arrays (n, 6) and (n, 6, 6)); nothing loops over tracks in Python.
Measurements are linear: z = H x + v, v ~ N(0, R), with H (m, 6) shared or (n, m, 6) per track. The network's tracks
(``perception.NetworkTracks``) and each CAV's knowledge (``perception.Knowledge``) are built from these calls.
"""

from __future__ import annotations

import numpy as np

STATE_DIM = 6
POS = np.array([0, 1])
VEL = np.array([2, 3])
ACC = np.array([4, 5])

H_POSITION = np.eye(STATE_DIM)[:2]
"""Measures (x, y)."""
H_POSITION_VELOCITY = np.eye(STATE_DIM)[:4]
"""Measures (x, y, ẋ, ẏ) (the on-board sensor)."""


def transition(dt_s: np.ndarray) -> np.ndarray:
    """F (n, 6, 6) for time steps ``dt_s`` (n,)."""
    dt = np.asarray(dt_s, float)
    f = np.broadcast_to(np.eye(STATE_DIM), dt.shape + (STATE_DIM, STATE_DIM)).copy()
    for i in range(2):
        f[..., i, 2 + i] = dt
        f[..., i, 4 + i] = 0.5 * dt * dt
        f[..., 2 + i, 4 + i] = dt
    return f


def process_noise(dt_s: np.ndarray, jerk_psd: float) -> np.ndarray:
    """Q (n, 6, 6) of white jerk with spectral density ``jerk_psd`` [m²/s⁵] per axis over ``dt_s`` (n,)."""
    dt = np.asarray(dt_s, float)
    block = np.stack([np.stack([dt**5 / 20, dt**4 / 8, dt**3 / 6], -1),
                      np.stack([dt**4 / 8, dt**3 / 3, dt**2 / 2], -1),
                      np.stack([dt**3 / 6, dt**2 / 2, dt], -1)], -2) * jerk_psd
    q = np.zeros(dt.shape + (STATE_DIM, STATE_DIM))
    for i in range(2):
        q[..., i::2, i::2] = block
    return q


def predict_state(x: np.ndarray, dt_s: np.ndarray) -> np.ndarray:
    """States (n, 6) ``dt_s`` (n,) later, without the covariance (e.g. where to steer a beam)."""
    dt = np.asarray(dt_s, float)[:, None]
    out = x.copy()
    out[:, 0:2] += dt * x[:, 2:4] + 0.5 * dt * dt * x[:, 4:6]
    out[:, 2:4] += dt * x[:, 4:6]
    return out


def road_psd(heading_rad: np.ndarray, along_psd: float, lateral_psd: float) -> np.ndarray:
    """(n, 2, 2) spatial jerk density of road-constrained motion: ``along_psd`` along the road direction ψ (n,),
    ``lateral_psd`` across it: q_a·h hᵀ + q_l·n nᵀ with h = (cos ψ, sin ψ), n = (−sin ψ, cos ψ)."""
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    m = np.empty(np.shape(heading_rad) + (2, 2))
    m[..., 0, 0] = along_psd * c * c + lateral_psd * s * s
    m[..., 1, 1] = along_psd * s * s + lateral_psd * c * c
    m[..., 0, 1] = m[..., 1, 0] = (along_psd - lateral_psd) * c * s
    return m


def predict(x: np.ndarray, p: np.ndarray, dt_s: np.ndarray, jerk_psd: float | np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """States (n, 6) and covariances (n, 6, 6) ``dt_s`` (n,) later (dt = 0 leaves a track unchanged).

    ``jerk_psd`` is the white-jerk spectral density: a scalar (the same on both axes) or (n, 2, 2) spatial
    densities (:func:`road_psd` for road-constrained motion). F P Fᵀ is computed block-wise (F = I + dt·S₂ + ½dt²·S₄
    with S_k the shift by k), ~5× cheaper than two batched 6 × 6 products; ``transition`` and ``process_noise`` give
    the matrices themselves."""
    dt = np.asarray(dt_s, float)
    a = dt[:, None, None]
    b = 0.5 * a * a
    fp = p.copy()
    fp[:, 0:2] += a * p[:, 2:4] + b * p[:, 4:6]
    fp[:, 2:4] += a * p[:, 4:6]
    out = fp.copy()
    out[:, :, 0:2] += a * fp[:, :, 2:4] + b * fp[:, :, 4:6]
    out[:, :, 2:4] += a * fp[:, :, 4:6]
    spatial = np.eye(2)[None] * float(jerk_psd) if np.ndim(jerk_psd) == 0 else np.asarray(jerk_psd, float)
    d2, d3, d4, d5 = dt**2, dt**3, dt**4, dt**5
    for (r, c), v in (((0, 0), d5 / 20), ((0, 2), d4 / 8), ((0, 4), d3 / 6), ((2, 2), d3 / 3),
                      ((2, 4), d2 / 2), ((4, 4), dt)):
        block = v[:, None, None] * spatial
        out[:, r:r + 2, c:c + 2] += block
        if r != c:
            out[:, c:c + 2, r:r + 2] += block
    return predict_state(x, dt), out


def update_scalar(x: np.ndarray, p: np.ndarray, z: np.ndarray, h: np.ndarray, r: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update of n tracks with one scalar measurement each: z (n,) = h (n, 6)·x + v, var(v) = r (n,)."""
    ph = np.einsum("nij,nj->ni", p, h)
    s = np.einsum("ni,ni->n", h, ph) + r
    gain = ph / s[:, None]
    x_new = x + gain * (z - np.einsum("ni,ni->n", h, x))[:, None]
    p_new = p - gain[:, :, None] * ph[:, None, :]
    return x_new, 0.5 * (p_new + np.swapaxes(p_new, 1, 2))


def update(x: np.ndarray, p: np.ndarray, z: np.ndarray, h: np.ndarray, r: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update of n tracks with measurements z (n, m), H (m, 6) or (n, m, 6), R (n, m, m) (Joseph form, so P
    stays symmetric positive definite). Returns the updated (x, P)."""
    h = np.broadcast_to(h, (x.shape[0],) + h.shape[-2:])
    ht = np.swapaxes(h, 1, 2)
    s = h @ p @ ht + r
    gain = np.swapaxes(np.linalg.solve(s, h @ p), 1, 2)
    innovation = z - np.einsum("nmj,nj->nm", h, x)
    x_new = x + np.einsum("nim,nm->ni", gain, innovation)
    i_kh = np.eye(STATE_DIM) - gain @ h
    p_new = i_kh @ p @ np.swapaxes(i_kh, 1, 2) + gain @ r @ np.swapaxes(gain, 1, 2)
    return x_new, 0.5 * (p_new + np.swapaxes(p_new, 1, 2))


def initial(z_pos: np.ndarray, r_pos: np.ndarray, vel: np.ndarray | None, r_vel: np.ndarray | None,
            speed_var_m2ps2: float | np.ndarray, accel_var_m2ps4: float) -> tuple[np.ndarray, np.ndarray]:
    """New tracks from a first fix: position z_pos (n, 2) with covariance r_pos (n, 2, 2); velocity ``vel`` (n, 2)
    with covariance ``r_vel`` (n, 2, 2) if measured, else 0 with covariance ``speed_var_m2ps2`` (a variance per axis,
    or (n, 2, 2), e.g. anisotropic along a road: ``road_psd``); acceleration 0 with variance ``accel_var_m2ps4``."""
    n = z_pos.shape[0]
    x = np.zeros((n, STATE_DIM))
    p = np.zeros((n, STATE_DIM, STATE_DIM))
    x[:, POS] = z_pos
    p[:, 0:2, 0:2] = r_pos
    if vel is None:
        p[:, 2:4, 2:4] = np.eye(2) * speed_var_m2ps2 if np.ndim(speed_var_m2ps2) == 0 else speed_var_m2ps2
    else:
        x[:, VEL] = vel
        p[:, 2:4, 2:4] = r_vel
    p[:, 4, 4] = p[:, 5, 5] = accel_var_m2ps4
    return x, p


def along_track(x: np.ndarray, p: np.ndarray, heading_rad: np.ndarray) -> dict[str, np.ndarray]:
    """Track states in the frame of a direction ψ (n,) (e.g. an observer's heading): position, velocity and
    acceleration along (s) and across (q, to the left) it, with their variances; (n,) arrays keyed
    ``s_m, q_m, vs_mps, vq_mps, as_mps2, aq_mps2`` and ``*_var``."""
    c, sn = np.cos(heading_rad), np.sin(heading_rad)
    out = {}
    for name, (i, j) in (("", (0, 1)), ("v", (2, 3)), ("a", (4, 5))):
        along = c * x[:, i] + sn * x[:, j]
        across = -sn * x[:, i] + c * x[:, j]
        var_along = c * c * p[:, i, i] + 2 * c * sn * p[:, i, j] + sn * sn * p[:, j, j]
        var_across = sn * sn * p[:, i, i] - 2 * c * sn * p[:, i, j] + c * c * p[:, j, j]
        unit = {"": "m", "v": "mps", "a": "mps2"}[name]
        out[f"{name}s_{unit}"], out[f"{name}q_{unit}"] = along, across
        out[f"{name}s_{unit}_var"], out[f"{name}q_{unit}_var"] = var_along, var_across
    return out
