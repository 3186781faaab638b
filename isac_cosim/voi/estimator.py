"""The value of information as a plug-in Gaussian conditional mutual information (MODEL 8).

    VoI(c → v) = I(y ; x_c | x_v)   [bit],  estimated over the F most recent samples of the pair as

    Î = ½ log₂ det(Σ̂_{y|x_v} + Φ) − ½ log₂ det(Σ̂_{y|x_v,x_c} + Φ),   clipped to [0, B],
    B = ½ log₂ det(Σ̂_y + Φ) / det(Φ).

Σ̂_{y|·} are the residual covariances of least-squares fits of y on an intercept and the named features, with the
degrees of freedom removed: RSS / (F − p), p = 1 + the number of non-constant regressors. Σ̂_y = S_yy / (F − 1).
Φ = diag(φ²) is an absolute floor for the targets' physical resolution (``voi.floor_*``), so Î is finite and within
B on every window: constant targets or features, collinear features, regime changes, anything. With the degrees of
freedom removed an independent candidate scores ≈ 0 (the clip at 0 leaves a small positive bias), and on
linear-Gaussian data Î → the closed form ½ log₂ det(Σ_{y|x_v} + Φ)/det(Σ_{y|x_v,x_c} + Φ).

Standard error (delta method, MODEL 8): with F samples, q = d_y·d_c regressors tested and m = min(d_y, d_c) (their
non-constant counts), var(Î) ≈ q/(2F²) + m·(1 − e^{−2Î/m})/F in nats². The first term is the null variance of the
likelihood-ratio statistic 2F·Î ~ χ²_q; the second the delta-method variance of the plug-in log-determinant ratio,
Σ_i ρ_i²/F over canonical correlations ρ_i, taken as equal.

``method="ratio"`` is the paper's simplified variant ½ log₂ det(Σ̂_{y|x_v} + Φ) − ½ log₂ det(Σ̂_{y|x_c} + Φ): the
same fits, with the numerator conditioned on x_c alone; it can be negative, and is clipped to [−B, B].

Windows with too few samples (F ≤ p of the largest fit) give (0.0 bit, ∞ stderr). No function here returns NaN.
Pure and batched over pairs: the scatter matrices of P windows are one compiled pass and one batched product, the
fits one batched solve.
"""

from __future__ import annotations

import math

import numba
import numpy as np

METHODS = ("mi", "ratio")
"""Estimator names accepted by ``method`` (``VoIConfig.estimator``)."""

RIDGE = 1e-9
"""Diagonal load of the standardised normal equations: keeps collinear or duplicated features solvable."""
_CONSTANT_REL_VAR = 1e-12
"""A column whose scatter is below this fraction of its mean square (or exactly 0) is constant."""
_LN2 = math.log(2.0)


def window_scatter(samples: np.ndarray, valid: np.ndarray | None = None, rows: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Sample counts (P,) and centred scatter matrices (P, D, D) of P windows of samples (P, F, D), or of the
    windows ``samples[rows]`` of a larger table when ``rows`` (P,) is given (read in place, without the copy).

    ``valid`` (P, F) marks the samples that exist (default: the finite rows). Each window is shifted by its first
    existing sample before the sums, which keeps them well conditioned whatever the data's offset. The shift, the
    counts and the column sums are one compiled pass (:func:`_shifted_windows`, numba; its plain NumPy reference
    is ``tests/voi/test_voi_estimator.py``), the scatter Σ_f x xᵀ one batched BLAS product."""
    samples = np.asarray(samples, dtype=np.float64)
    if not samples.flags.c_contiguous:
        samples = np.ascontiguousarray(samples)
    index = np.arange(samples.shape[0]) if rows is None else np.asarray(rows, np.int64)
    p, (f, d) = index.size, samples.shape[1:]
    ok = (np.ones((p, f), np.bool_) if valid is None
          else np.ascontiguousarray(np.broadcast_to(np.asarray(valid, bool), (p, f))))
    x = np.empty((p, f, d))
    n = np.empty(p)
    total = np.empty((p, d))
    _shifted_windows(samples, index, ok, x, n, total)
    scatter = np.matmul(np.swapaxes(x, 1, 2), x)  # Σ_f x xᵀ (batched BLAS; ~8× faster than the einsum)
    scatter -= total[:, :, None] * total[:, None, :] / np.maximum(n, 1.0)[:, None, None]
    return n, scatter


@numba.njit(cache=True)
def _shifted_windows(table: np.ndarray, rows: np.ndarray, valid: np.ndarray, x_out: np.ndarray, n_out: np.ndarray,
                     total_out: np.ndarray) -> None:
    """Per window p, samples = table[rows[p]] (F, D): a sample exists where ``valid`` (P, F) and all its entries
    are finite; x_out (P, F, D) = sample − the first existing one (0 for missing samples), n_out (P,) the existing
    ones, total_out (P, D) = Σ_f x_out summed in sample order (NumPy's order for D ≥ 2)."""
    n_p, n_f, n_d = x_out.shape
    ok = np.empty(n_f, np.bool_)
    for p in range(n_p):
        samples = table[rows[p]]
        first = -1
        count = 0
        for f in range(n_f):
            good = valid[p, f]
            if good:
                for d in range(n_d):
                    if not np.isfinite(samples[f, d]):
                        good = False
                        break
            ok[f] = good
            if good:
                count += 1
                if first < 0:
                    first = f
        n_out[p] = count
        for f in range(n_f):
            for d in range(n_d):
                v = samples[f, d] - samples[first, d] if ok[f] else 0.0
                x_out[p, f, d] = v
                if f == 0:
                    total_out[p, d] = v
                else:
                    total_out[p, d] += v


def plugin_voi(n: np.ndarray, scatter: np.ndarray, own_dim: int, cand_dim: int, floor: np.ndarray,
               method: str = "mi") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The estimator of the module docstring on scatter matrices (P, D, D) of columns [x_v | x_c | y].

    Parameters: n (P,) sample counts; own_dim d_x (may be 0), cand_dim d_c; floor φ (d_y,) target resolution
    (Φ = diag(φ²)); method 'mi' or 'ratio'. Returns (bits (P,), stderr (P,) [bit], bound B (P,) [bit]).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    scatter = np.asarray(scatter, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    n_pairs, d, _ = scatter.shape
    y = np.arange(own_dim + cand_dim, d)
    phi2 = np.asarray(floor, dtype=np.float64) ** 2
    if phi2.shape != (y.size,) or not (phi2 > 0).all():
        raise ValueError(f"floor must hold {y.size} positive resolutions, got {floor!r}")
    if n_pairs == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    diag = np.diagonal(scatter, axis1=1, axis2=2)
    varying = diag > _CONSTANT_REL_VAR * np.maximum(np.abs(diag).max(axis=1, keepdims=True), 1e-300)
    varying &= diag > 0
    own, cand = np.arange(own_dim), np.arange(own_dim, own_dim + cand_dim)
    with np.errstate(divide="ignore", invalid="ignore"):
        logdet_v, p_v = _residual_logdet(scatter, varying, own, y, n, phi2)
        logdet_y, _ = _residual_logdet(scatter, varying, own[:0], y, n, phi2)
        if method == "mi":
            logdet_c, p_c = _residual_logdet(scatter, varying, np.concatenate([own, cand]), y, n, phi2)
        else:
            logdet_c, p_c = _residual_logdet(scatter, varying, cand, y, n, phi2)
        bound = np.maximum(0.5 * (logdet_y - np.log(phi2).sum()), 0.0)
        nats = 0.5 * (logdet_v - logdet_c)
        nats = np.clip(nats, 0.0 if method == "mi" else -bound, bound)
        usable = (n > np.maximum(p_v, p_c)) & np.isfinite(nats)
        q_y = varying[:, y].sum(axis=1)
        q_c = varying[:, cand].sum(axis=1)
        m = np.maximum(np.minimum(q_y, q_c), 1)
        var = q_y * q_c / (2.0 * n * n) + m * -np.expm1(-2.0 * np.abs(nats) / m) / n
        stderr = np.sqrt(var)
    bits = np.where(usable, nats / _LN2, 0.0)
    return bits, np.where(usable, stderr / _LN2, np.inf), np.where(np.isfinite(bound), bound / _LN2, 0.0)


def _residual_logdet(scatter: np.ndarray, varying: np.ndarray, x_idx: np.ndarray, y_idx: np.ndarray, n: np.ndarray,
                     phi2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """log det(RSS/(n − p) + Φ) of the fit of y on [1, x] (P,) and p (P,) = 1 + the varying columns of x."""
    s_yy = scatter[:, y_idx[:, None], y_idx]
    rss = s_yy.copy()
    p = 1.0 + varying[:, x_idx].sum(axis=1)
    if x_idx.size:
        s_xx = scatter[:, x_idx[:, None], x_idx]
        s_xy = scatter[:, x_idx[:, None], y_idx]
        vx = varying[:, x_idx]
        scale = np.where(vx, np.sqrt(np.where(vx, np.diagonal(s_xx, axis1=1, axis2=2), 1.0)), 1.0)
        a = s_xx / (scale[:, :, None] * scale[:, None, :])
        a = np.where(vx[:, :, None] & vx[:, None, :], a, 0.0)
        a[:, np.arange(x_idx.size), np.arange(x_idx.size)] = np.where(vx, 1.0 + RIDGE, 1.0)
        b = np.where(vx[:, :, None], s_xy / scale[:, :, None], 0.0)
        rss = rss - np.swapaxes(b, 1, 2) @ np.linalg.solve(a, b)
    rss = 0.5 * (rss + np.swapaxes(rss, 1, 2))
    sigma = rss / np.maximum(n - p, 1.0)[:, None, None]
    sigma[:, np.arange(y_idx.size), np.arange(y_idx.size)] = np.maximum(
        np.diagonal(sigma, axis1=1, axis2=2), 0.0) + phi2
    sign, logdet = np.linalg.slogdet(sigma)
    return np.where(sign > 0, logdet, np.log(phi2).sum()), p


def estimate_voi_batch(target: np.ndarray, own: np.ndarray | None, candidate: np.ndarray, *, floor: np.ndarray,
                       valid: np.ndarray | None = None, method: str = "mi") -> tuple[np.ndarray, np.ndarray]:
    """VoI(c → v) [bit] and its standard error [bit] of P pairs from windows target (P, F, d_y), own (P, F, d_x) or
    None, candidate (P, F, d_c); ``valid`` (P, F) marks existing samples (rows with a non-finite entry never
    count). Returns (bits (P,), stderr (P,))."""
    target = np.asarray(target, dtype=np.float64)
    candidate = np.asarray(candidate, dtype=np.float64)
    if target.ndim != 3 or candidate.ndim != 3 or target.shape[:2] != candidate.shape[:2]:
        raise ValueError(f"target and candidate must be (P, F, d) arrays with equal P and F, got {target.shape} and "
                         f"{candidate.shape}")
    own = np.zeros(target.shape[:2] + (0,)) if own is None else np.asarray(own, dtype=np.float64)
    if own.ndim != 3 or own.shape[:2] != target.shape[:2]:
        raise ValueError(f"own must be a (P, F, d_x) array with P, F = {target.shape[:2]}, got {own.shape}")
    n, scatter = window_scatter(np.concatenate([own, candidate, target], axis=2), valid)
    bits, stderr, _ = plugin_voi(n, scatter, own.shape[2], candidate.shape[2], floor, method)
    return bits, stderr


def estimate_voi(target: np.ndarray, own: np.ndarray | None, candidate: np.ndarray, *, floor: np.ndarray,
                 method: str = "mi") -> tuple[float, float]:
    """VoI(c → v) of one pair from F samples: target (F, d_y), own (F, d_x) or None, candidate (F, d_c).
    Returns (bits, stderr) (module docstring)."""
    target = np.asarray(target, dtype=np.float64)
    candidate = np.asarray(candidate, dtype=np.float64)
    if target.ndim != 2 or candidate.ndim != 2:
        raise ValueError(f"target and candidate must be (F, d) arrays, got {target.shape} and {candidate.shape}")
    own_arr = None if own is None else np.asarray(own, dtype=np.float64)[None]
    bits, stderr = estimate_voi_batch(target[None], own_arr, candidate[None], floor=floor, method=method)
    return float(bits[0]), float(stderr[0])


def voi_bound(target: np.ndarray, floor: np.ndarray) -> float:
    """B = ½ log₂ det(Σ̂_y + Φ)/det(Φ) of one window of targets (F, d_y) [bit] (the estimate never exceeds it)."""
    target = np.asarray(target, dtype=np.float64)
    n, scatter = window_scatter(target[None])
    sigma = scatter[0] / max(n[0] - 1.0, 1.0) + np.diag(np.asarray(floor, float) ** 2)
    return float(0.5 * (np.linalg.slogdet(sigma)[1] - np.log(np.asarray(floor, float) ** 2).sum()) / _LN2)
