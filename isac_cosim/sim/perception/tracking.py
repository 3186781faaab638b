"""Batched 2-D Kalman tracks with constant acceleration (MODEL 7.3): the filter behind every track of the project.

A track holds the state x = (x, y, ẋ, ẏ, ẍ, ÿ) in network coordinates and its covariance P (6 × 6). Motion between
updates is constant acceleration driven by white jerk of spectral density q per axis, so over dt

    F = [[I, dt·I, ½dt²·I], [0, I, dt·I], [0, 0, I]],
    Q = q·[[dt⁵/20, dt⁴/8, dt³/6], [dt⁴/8, dt³/3, dt²/2], [dt³/6, dt²/2, dt]] ⊗ I₂.

Road-constrained motion (:func:`road_psd`): along the direction ψ of the road the jerk density is q, across it
a much smaller q_lat, so a track's lateral velocity stays near zero unless the measurements insist (vehicles drift
across lanes slowly); ψ comes from the map (``traffic/roadmap.py``), not from the vehicle.

Every function works on n tracks at once (arrays (n, 6) and (n, 6, 6)); nothing loops over tracks in Python. The
prediction and the update are compiled kernels (numba; they cost ~10× less than the equivalent batched NumPy on the
few hundred tracks of a slot, ``scripts/bench_cosim.py``); their plain NumPy references are in the tests.
Measurements are linear: z = H x + v, v ~ N(0, R), with H (m, 6) shared or (n, m, 6) per track. The network's tracks
(``perception.NetworkTracks``) and each CAV's knowledge (``perception.Knowledge``) are built from these calls.
"""

from __future__ import annotations

import numba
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
    _road_psd_kernel(np.ravel(c), np.ravel(s), float(along_psd), float(lateral_psd), m.reshape(-1, 2, 2))
    return m


@numba.njit(cache=True)
def _road_psd_kernel(c: np.ndarray, s: np.ndarray, along: float, lateral: float, out: np.ndarray) -> None:
    """The entries of :func:`road_psd` from cos ψ, sin ψ (n,) (NumPy's) into out (n, 2, 2), each with the plain
    NumPy expression's operations in its order (the reference in ``tests/sim/test_tracking.py``)."""
    for k in range(c.size):
        out[k, 0, 0] = along * c[k] * c[k] + lateral * s[k] * s[k]
        out[k, 1, 1] = along * s[k] * s[k] + lateral * c[k] * c[k]
        v = (along - lateral) * c[k] * s[k]
        out[k, 0, 1] = v
        out[k, 1, 0] = v


def predict(x: np.ndarray, p: np.ndarray, dt_s: np.ndarray, jerk_psd: float | np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """States (n, 6) and covariances (n, 6, 6) ``dt_s`` (n,) later (dt = 0 leaves a track unchanged):
    x' = F x, P' = F P Fᵀ + Q (``transition``, ``process_noise``).

    ``jerk_psd`` is the white-jerk spectral density: a scalar (the same on both axes) or (n, 2, 2) spatial
    densities (:func:`road_psd` for road-constrained motion). A compiled kernel (numba) over the tracks; its plain
    NumPy reference is ``tests/sim/test_tracking.py``."""
    x = np.ascontiguousarray(x, np.float64)
    p = np.ascontiguousarray(p, np.float64)
    dt = np.ascontiguousarray(np.broadcast_to(np.asarray(dt_s, np.float64), (x.shape[0],)))
    x_out = np.empty_like(x)
    p_out = np.empty_like(p)
    _predict_kernel(x, p, dt, _spatial(jerk_psd), x_out, p_out)
    return x_out, p_out


def _spatial(jerk_psd: float | np.ndarray) -> np.ndarray:
    """(1, 2, 2) or (n, 2, 2) spatial jerk densities of a scalar or (n, 2, 2) ``jerk_psd``."""
    if np.ndim(jerk_psd) == 0:
        return np.eye(2)[None] * float(jerk_psd)
    return np.ascontiguousarray(jerk_psd, np.float64).reshape(-1, 2, 2)


@numba.njit(cache=True, inline="always")
def _predict_one(x: np.ndarray, p: np.ndarray, a: float, s: np.ndarray, fp: np.ndarray, x_out: np.ndarray,
                 p_out: np.ndarray) -> None:
    """One track: x (6,), p (6, 6) predicted over dt = ``a`` with spatial density s (2, 2) into x_out, p_out;
    F = I + dt·S₂ + ½dt²·S₄ (S_k: shift by k), applied to rows then columns; Q added block-wise; fp (6, 6) scratch."""
    b = 0.5 * a * a
    for j in range(2):
        x_out[j] = x[j] + a * x[j + 2] + b * x[j + 4]
        x_out[j + 2] = x[j + 2] + a * x[j + 4]
        x_out[j + 4] = x[j + 4]
    for c in range(6):
        for j in range(2):
            fp[j, c] = p[j, c] + a * p[j + 2, c] + b * p[j + 4, c]
            fp[j + 2, c] = p[j + 2, c] + a * p[j + 4, c]
            fp[j + 4, c] = p[j + 4, c]
    for r in range(6):
        for j in range(2):
            p_out[r, j] = fp[r, j] + a * fp[r, j + 2] + b * fp[r, j + 4]
            p_out[r, j + 2] = fp[r, j + 2] + a * fp[r, j + 4]
            p_out[r, j + 4] = fp[r, j + 4]
    d2 = a * a
    d3 = d2 * a
    d4 = d3 * a
    d5 = d4 * a
    coef = ((0, 0, d5 / 20.0), (0, 2, d4 / 8.0), (0, 4, d3 / 6.0), (2, 2, d3 / 3.0), (2, 4, d2 / 2.0),
            (4, 4, a))
    for r, c, v in coef:
        for i in range(2):
            for j in range(2):
                q = v * s[i, j]
                p_out[r + i, c + j] += q
                if r != c:
                    p_out[c + i, r + j] += q


@numba.njit(cache=True)
def _predict_kernel(x: np.ndarray, p: np.ndarray, dt: np.ndarray, spatial: np.ndarray, x_out: np.ndarray,
                    p_out: np.ndarray) -> None:
    """:func:`_predict_one` of every track (x (n, 6), p (n, 6, 6), dt (n,), spatial (1 or n, 2, 2))."""
    fp = np.empty((6, 6))
    shared = spatial.shape[0] == 1
    for k in range(x.shape[0]):
        _predict_one(x[k], p[k], dt[k], spatial[0] if shared else spatial[k], fp, x_out[k], p_out[k])


def update_scalar(x: np.ndarray, p: np.ndarray, z: np.ndarray, h: np.ndarray, r: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update of n tracks with one scalar measurement each: z (n,) = h (n, 6)·x + v, var(v) = r (n,)."""
    return update(x, p, np.asarray(z, np.float64)[:, None], np.asarray(h, np.float64)[:, None, :],
                  np.asarray(r, np.float64)[:, None, None])


def update(x: np.ndarray, p: np.ndarray, z: np.ndarray, h: np.ndarray, r: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update of n tracks with measurements z (n, m), H (m, 6) or (n, m, 6), R (n, m, m) (Joseph form, so P
    stays symmetric positive definite). Returns the updated (x, P). A compiled kernel (numba; S⁻¹ through its
    Cholesky factor); the plain NumPy reference is ``tests/sim/test_tracking.py``."""
    x = np.ascontiguousarray(x, np.float64)
    p = np.ascontiguousarray(p, np.float64)
    z = np.ascontiguousarray(z, np.float64).reshape(x.shape[0], -1)
    m = z.shape[1]
    h = np.ascontiguousarray(h, np.float64).reshape(-1, m, STATE_DIM)
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(r, np.float64), (x.shape[0], m, m)))
    x_out = np.empty_like(x)
    p_out = np.empty_like(p)
    rows = _selected_rows(h)
    if rows is None:
        _update_kernel(x, p, z, h, r, x_out, p_out)
    else:
        _update_selection_kernel(x, p, z, rows, r, x_out, p_out)
    return x_out, p_out


def is_selection(h: np.ndarray) -> bool:
    """Whether a shared H (m, 6) is rows of the identity (what :func:`predict_update_rows` takes)."""
    h = np.asarray(h, np.float64)
    return _selected_rows(h.reshape(1, -1, STATE_DIM)) is not None


def _selected_rows(h: np.ndarray) -> np.ndarray | None:
    """The state components (m,) that a shared H (1, m, 6) selects when it is rows of the identity (``H_POSITION``,
    ``H_POSITION_VELOCITY``, I: every measurement of the project but the scalar ones), else None."""
    if h.shape[0] != 1:
        return None
    key = h.tobytes()
    if key in _SELECTIONS:
        return _SELECTIONS[key]
    rows = np.argmax(h[0], axis=1)
    found = rows if np.array_equal(h[0], np.eye(STATE_DIM)[rows]) else None
    if len(_SELECTIONS) < 64:  # the few shared H of the project (arbitrary scalar rows are not kept)
        _SELECTIONS[key] = found
    return found


_SELECTIONS: dict[bytes, np.ndarray | None] = {}
""":func:`_selected_rows` of the shared H already seen, by their bytes (m follows from the length)."""


@numba.njit(cache=True, inline="always")
def _gain(s: np.ndarray, ph: np.ndarray, chol: np.ndarray, gain: np.ndarray) -> None:
    """The Kalman gain K = P Hᵀ S⁻¹ of one track: Cholesky S = L Lᵀ of the lower triangle of ``s`` (m, m) into
    ``chol``, then each row of K solves S kᵢ = (P Hᵀ)ᵢ (``ph`` (6, m); S symmetric) by forward and backward
    substitution into ``gain`` (6, m; fastest with contiguous columns, as the kernels allocate it: the six
    substitutions run interleaved, each entry's operations in the order of the plain row-by-row solve)."""
    m = s.shape[0]
    for a in range(m):
        for b in range(a + 1):
            acc = s[a, b]
            for c in range(b):
                acc -= chol[a, c] * chol[b, c]
            if a == b:
                chol[a, a] = np.sqrt(acc)
            else:
                chol[a, b] = acc / chol[b, b]
    kt = gain.T  # the six rows side by side: each entry's operations in the same order, the rows interleaved
    for a in range(m):
        for i in range(6):
            kt[a, i] = ph[i, a]
        for c in range(a):
            for i in range(6):
                kt[a, i] -= chol[a, c] * kt[c, i]
        for i in range(6):
            kt[a, i] /= chol[a, a]
    for a in range(m - 1, -1, -1):
        for c in range(a + 1, m):
            for i in range(6):
                kt[a, i] -= chol[c, a] * kt[c, i]
        for i in range(6):
            kt[a, i] /= chol[a, a]


@numba.njit(cache=True, inline="always")
def _joseph(p: np.ndarray, ikh: np.ndarray, gain: np.ndarray, r: np.ndarray, tmp: np.ndarray, rk: np.ndarray,
            p_out: np.ndarray) -> None:
    """P⁺ = (I − KH) P (I − KH)ᵀ + K R Kᵀ of one track (Joseph form, symmetric by construction): p (6, 6), ikh = I − KH
    (6, 6), gain K (6, m), r (m, m); ``tmp`` (6, 6) and ``rk`` (6, m) scratch (rk[j, a] = (R Kᵀ)[a, j], computed once
    per column of K, not per entry of P⁺); writes ``p_out`` (6, 6)."""
    m = gain.shape[1]
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for c in range(6):
                acc += ikh[i, c] * p[c, j]
            tmp[i, j] = acc
    for j in range(6):
        for a in range(m):
            g = 0.0
            for b in range(m):
                g += r[a, b] * gain[j, b]
            rk[j, a] = g
    for i in range(6):
        for j in range(i, 6):
            acc = 0.0
            for c in range(6):
                acc += tmp[i, c] * ikh[j, c]
            for a in range(m):
                acc += gain[i, a] * rk[j, a]
            p_out[i, j] = acc
            p_out[j, i] = acc


@numba.njit(cache=True)
def _update_kernel(x: np.ndarray, p: np.ndarray, z: np.ndarray, h: np.ndarray, r: np.ndarray, x_out: np.ndarray,
                   p_out: np.ndarray) -> None:
    m = z.shape[1]
    ph = np.empty((6, m))
    s = np.empty((m, m))
    chol = np.empty((m, m))
    gain = np.empty((m, 6)).T  # (6, m), each column contiguous (_gain)
    ikh = np.empty((6, 6))
    tmp = np.empty((6, 6))
    rk = np.empty((6, m))
    shared = h.shape[0] == 1
    for k in range(x.shape[0]):
        hk = h[0] if shared else h[k]
        for i in range(6):
            for a in range(m):
                acc = 0.0
                for j in range(6):
                    acc += p[k, i, j] * hk[a, j]
                ph[i, a] = acc
        for a in range(m):
            for b in range(m):
                acc = r[k, a, b]
                for j in range(6):
                    acc += hk[a, j] * ph[j, b]
                s[a, b] = acc
        _gain(s, ph, chol, gain)
        for i in range(6):
            x_out[k, i] = x[k, i]
        for a in range(m):
            innov = z[k, a]
            for j in range(6):
                innov -= hk[a, j] * x[k, j]
            for i in range(6):
                x_out[k, i] += gain[i, a] * innov
        for i in range(6):
            for j in range(6):
                acc = 1.0 if i == j else 0.0
                for a in range(m):
                    acc -= gain[i, a] * hk[a, j]
                ikh[i, j] = acc
        _joseph(p[k], ikh, gain, r[k], tmp, rk, p_out[k])


@numba.njit(cache=True, inline="always")
def _update_selection_one(x: np.ndarray, p: np.ndarray, z: np.ndarray, rows: np.ndarray, r: np.ndarray,
                          ph: np.ndarray, s: np.ndarray, chol: np.ndarray, gain: np.ndarray, ikh: np.ndarray,
                          tmp: np.ndarray, rk: np.ndarray, x_out: np.ndarray, p_out: np.ndarray) -> None:
    """One track of :func:`_update_selection_kernel`: x (6,), p (6, 6), z (m,), r (m, m) into x_out, p_out; ph (6, m),
    s, chol (m, m), gain, rk (6, m), ikh, tmp (6, 6) scratch."""
    m = z.shape[0]
    for a in range(m):  # S = H P Hᵀ + R = P[rows, rows] + R (lower triangle), P Hᵀ = P[:, rows]
        for b in range(a + 1):
            s[a, b] = r[a, b] + p[rows[a], rows[b]]
    for i in range(6):
        for a in range(m):
            ph[i, a] = 0.0 + p[i, rows[a]]
    _gain(s, ph, chol, gain)
    for i in range(6):
        x_out[i] = x[i]
    for a in range(m):
        innov = z[a] - x[rows[a]]
        for i in range(6):
            x_out[i] += gain[i, a] * innov
    for i in range(6):
        for j in range(6):
            ikh[i, j] = 1.0 if i == j else 0.0
        for a in range(m):
            ikh[i, rows[a]] -= gain[i, a]
    _joseph(p, ikh, gain, r, tmp, rk, p_out)


@numba.njit(cache=True)
def _update_selection_kernel(x: np.ndarray, p: np.ndarray, z: np.ndarray, rows: np.ndarray, r: np.ndarray,
                             x_out: np.ndarray, p_out: np.ndarray) -> None:
    """:func:`_update_kernel` for H = I[rows]: the products with H's zeros and ones skipped. They are exact in floating
    point, so the result is the same to the bit (but for the sign of an exact zero); the general kernel is the
    reference in the tests."""
    m = z.shape[1]
    ph = np.empty((6, m))
    s = np.empty((m, m))
    chol = np.empty((m, m))
    gain = np.empty((m, 6)).T  # (6, m), each column contiguous (_gain)
    ikh = np.empty((6, 6))
    tmp = np.empty((6, 6))
    rk = np.empty((6, m))
    for k in range(x.shape[0]):
        _update_selection_one(x[k], p[k], z[k], rows, r[k], ph, s, chol, gain, ikh, tmp, rk, x_out[k], p_out[k])


@numba.njit(cache=True)
def _predict_update_kernel(x: np.ndarray, p: np.ndarray, dt: np.ndarray, spatial: np.ndarray, z: np.ndarray,
                           rows: np.ndarray, r: np.ndarray, x_out: np.ndarray, p_out: np.ndarray) -> None:
    """:func:`_predict_kernel` then :func:`_update_selection_kernel`, track by track (the same operations, so the
    same result to the bit, without the intermediate arrays)."""
    m = z.shape[1]
    fp = np.empty((6, 6))
    xp = np.empty(6)
    pp = np.empty((6, 6))
    ph = np.empty((6, m))
    s = np.empty((m, m))
    chol = np.empty((m, m))
    gain = np.empty((m, 6)).T  # (6, m), each column contiguous (_gain)
    ikh = np.empty((6, 6))
    tmp = np.empty((6, 6))
    rk = np.empty((6, m))
    shared = spatial.shape[0] == 1
    for k in range(x.shape[0]):
        _predict_one(x[k], p[k], dt[k], spatial[0] if shared else spatial[k], fp, xp, pp)
        _update_selection_one(xp, pp, z[k], rows, r[k], ph, s, chol, gain, ikh, tmp, rk, x_out[k], p_out[k])


@numba.njit(cache=True)
def _predict_update_rows_kernel(rows: np.ndarray, dt: np.ndarray, x: np.ndarray, p: np.ndarray,
                                spatial: np.ndarray, z: np.ndarray, sel: np.ndarray, r: np.ndarray) -> None:
    """:func:`_predict_update_kernel` in place on the store rows ``rows`` (n,) of x (N, 6), p (N, 6, 6), item i
    (dt[i], spatial[i] or spatial[0], z[i], r[i]) updating row rows[i]; items with rows[i] < 0 are skipped."""
    m = z.shape[1]
    fp = np.empty((6, 6))
    xp = np.empty(6)
    pp = np.empty((6, 6))
    ph = np.empty((6, m))
    s = np.empty((m, m))
    chol = np.empty((m, m))
    gain = np.empty((m, 6)).T  # (6, m), each column contiguous (_gain)
    ikh = np.empty((6, 6))
    tmp = np.empty((6, 6))
    rk = np.empty((6, m))
    shared = spatial.shape[0] == 1
    for i in range(rows.size):
        k = rows[i]
        if k < 0:
            continue
        _predict_one(x[k], p[k], dt[i], spatial[0] if shared else spatial[i], fp, xp, pp)
        _update_selection_one(xp, pp, z[i], sel, r[i], ph, s, chol, gain, ikh, tmp, rk, x[k], p[k])


def predict_update_rows(rows: np.ndarray, dt_s: np.ndarray, x: np.ndarray, p: np.ndarray,
                        jerk_psd: float | np.ndarray, z: np.ndarray, h: np.ndarray, r: np.ndarray) -> None:
    """:func:`predict_update` in place on a track store: for each item i with rows[i] ≥ 0, the track x[rows[i]]
    (x (N, 6), p (N, 6, 6), C-contiguous float64) is predicted ``dt_s[i]`` ahead under ``jerk_psd`` (scalar or (n, 2,
    2), per item) and updated with z[i] (n, m), R r[i] (n, m, m), H (m, 6) rows of the identity. Rows must be unique
    (each track is read before it is written). The same operations as :func:`predict_update`, so the same result
    to the bit, without gathering and scattering the tracks."""
    z = np.ascontiguousarray(z, np.float64).reshape(len(rows), -1)
    m = z.shape[1]
    sel = _selected_rows(np.asarray(h, np.float64).reshape(-1, m, STATE_DIM))
    if sel is None:
        raise ValueError("predict_update_rows needs H = rows of the identity")
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(r, np.float64), (len(rows), m, m)))
    dt = np.ascontiguousarray(np.broadcast_to(np.asarray(dt_s, np.float64), (len(rows),)))
    _predict_update_rows_kernel(np.ascontiguousarray(rows, np.int64), dt, x, p, _spatial(jerk_psd), z, sel, r)


def predict_update(x: np.ndarray, p: np.ndarray, dt_s: np.ndarray, jerk_psd: float | np.ndarray, z: np.ndarray,
                   h: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`update` of the tracks :func:`predict` gives (x (n, 6), p (n, 6, 6) ``dt_s`` (n,) later under
    ``jerk_psd``) with z (n, m), H (m, 6), R (n, m, m): one compiled pass when H is rows of the identity (the
    result is that of the two calls to the bit), else the two calls."""
    x = np.ascontiguousarray(x, np.float64)
    z = np.ascontiguousarray(z, np.float64).reshape(x.shape[0], -1)
    m = z.shape[1]
    hh = np.asarray(h, np.float64).reshape(-1, m, STATE_DIM)
    rows = _selected_rows(hh)
    if rows is None:
        xp, pp = predict(x, p, dt_s, jerk_psd)
        return update(xp, pp, z, h, r)
    p = np.ascontiguousarray(p, np.float64)
    dt = np.ascontiguousarray(np.broadcast_to(np.asarray(dt_s, np.float64), (x.shape[0],)))
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(r, np.float64), (x.shape[0], m, m)))
    x_out = np.empty_like(x)
    p_out = np.empty_like(p)
    _predict_update_kernel(x, p, dt, _spatial(jerk_psd), z, rows, r, x_out, p_out)
    return x_out, p_out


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
