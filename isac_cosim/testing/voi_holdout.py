"""The hold-out Monte-Carlo VoI estimator this project used before MODEL 8's revision (``voi.estimator`` replaced it).

It is kept, unchanged, as the reference of ``scripts/bench_voi.py`` (the new estimator must be no slower on the
same windows) and because its failure is instructive: on windows whose fit half is nearly deterministic the
fitted residual covariances collapse and the held-out log-likelihood ratios explode (10⁸–10¹² bits).
Nothing in the co-simulation calls it.

    VoI(c → v) = I(y ; x_c | x_v) = E[ log₂ p(y | x_v, x_c) − log₂ p(y | x_v) ]   [bit]

Both conditionals are Gaussian linear regressions (intercept, ridge-regularised coefficients, full residual
covariance). They are fitted on the older part of the window (the first n_fit = F − n_hold samples) and the
per-sample log-likelihood ratio is averaged over the newer n_hold = ⌊holdout·F + ½⌋ samples; the standard error
is the sample standard deviation of that ratio / √n_hold. In-sample averaging would be biased upward (the richer
model always fits its own data better). Out of sample the bias has the other sign: fitted coefficients cost
the richer model more, ½·d_y·Δq/n_fit nats to first order (Δq extra coefficients per target dimension), which
at F = 200, d_x = d_c = 4, d_y = 2 is ≈ −0.07 bit, more than the default DL_th. ``bias_correction=True``
(default) adds back its Gaussian-design expectation ½·d_y·[q₁/(n_fit − q₁ − 1) − q₀/(n_fit − q₀ − 1)] nats
(q₁, q₀ the effective coefficient counts of the numerator and denominator models), so an independent
candidate scores ≈ 0 on average and the linear-Gaussian closed form is met without an O(1/F) offset.
``bias_correction=False`` gives the plain hold-out mean of MODEL 8.

``method="ratio"`` is the paper's simplified variant E[log₂ p(y | x_c) − log₂ p(y | x_v)] (its second line):
the same machinery with the numerator model conditioned on x_c alone. It can be negative.

Conventions shared by every function here:

* ridge is dimensionless: it is added to the diagonal of the standardised feature covariance (the penalty
  on feature j is ``ridge · Var(x_j)``), so estimates do not depend on units or offsets. Values below 1e-10
  are raised to 1e-10 so that rank-deficient designs (duplicated columns, ridge = 0) stay solvable.
* a column that is constant over the fit part (to rounding) carries nothing: its coefficient is ≈ 0, it
  counts for no degree of freedom, and a constant target dimension adds neither information nor correction.
* the residual covariance is the ridge-penalised one, S_yy − Ŵᵀ S_xy (exceeds the plain residual covariance by
  ŴᵀΛŴ = O(ridge)), scaled by n_fit/(n_fit − 1 − q) for the degrees of freedom, plus a floor of 1e-9 of each
  target's variance (a deterministic relation scores ≈ 15 bit per target dimension instead of ∞).
* too few samples — fewer than q_max + 3 fit samples (q_max = d_x + d_c for 'mi', max(d_x, d_c) for 'ratio')
  or fewer than 2 held-out ones — give (0.0 bit, ∞ stderr): no evidence of value, unbounded uncertainty.
  No function here returns NaN.
* the standard error covers the hold-out noise only, not the noise of the fitted coefficients. That is
  negligible for informative candidates (coverage of ±1.96·stderr ≈ 95 %) but not near VoI = 0, where the
  coverage drops to ≈ 85 %.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

METHODS = ("mi", "ratio")
"""Estimator names accepted by ``method`` (``VoIConfig.estimator``)."""

RIDGE_MIN = 1e-10
"""Smallest effective ridge (dimensionless); keeps rank-deficient designs solvable."""

VARIANCE_FLOOR = 1e-9
"""Residual-covariance floor, relative to each target's variance over the fit part."""

_CONSTANT_REL_VAR = 1e-13
_LN2 = math.log(2.0)


def holdout_split(n_valid: np.ndarray, holdout: float) -> tuple[np.ndarray, np.ndarray]:
    """Sizes of the fit and held-out parts of windows holding ``n_valid`` samples (MODEL 8).

    n_hold = ⌊holdout · n + ½⌋ (the newest samples), n_fit = n − n_hold (the oldest).

    Parameters: ``n_valid`` (P,) int, ``holdout`` in (0, 1).
    Returns: ``n_fit`` (P,) int64, ``n_hold`` (P,) int64.
    """
    n = np.asarray(n_valid, dtype=np.int64)
    n_hold = np.minimum(np.floor(holdout * n + 0.5).astype(np.int64), n)
    return n - n_hold, n_hold


def min_fit_samples(own_dim: int, cand_dim: int, method: str = "mi") -> int:
    """Fewest fit samples for which an estimate is returned: q_max + 3 (see the module docstring)."""
    q_max = own_dim + cand_dim if method == "mi" else max(own_dim, cand_dim)
    return q_max + 3


def estimate_voi(target: np.ndarray, own: np.ndarray | None, candidate: np.ndarray, *, holdout: float = 0.5,
                 ridge: float = 1e-3, method: str = "mi", bias_correction: bool = True) -> tuple[float, float]:
    """VoI(c → v) of one (CAV, candidate) pair from F chronological samples (MODEL 8).

    Parameters
    ----------
    target : (F, d_y) float — y, the prediction target; row f is the sample observed f-th (oldest first).
    own : (F, d_x) float or None — x_v, the CAV's own state (d_x = 0 or None: no own state).
    candidate : (F, d_c) float — x_c, the candidate's state.
    holdout : share of the newest samples held out for averaging the log-likelihood ratio.
    ridge : dimensionless ridge of the conditional Gaussian fits.
    method : 'mi' (I(y; x_c | x_v)) or 'ratio' (the paper's simplified E[log₂ p(y|x_c) − log₂ p(y|x_v)]).
    bias_correction : add back the expected finite-sample cost of the richer model (module docstring).

    Samples with any non-finite entry are dropped (the split is chronological among the remaining ones).

    Returns
    -------
    (bits, stderr) : the estimate [bit] and its standard error [bit] = sample std of the per-sample
    log-likelihood ratio / √n_hold. (0.0, inf) when there are too few samples.
    """
    target = np.asarray(target, dtype=np.float64)
    candidate = np.asarray(candidate, dtype=np.float64)
    if target.ndim != 2 or candidate.ndim != 2:
        raise ValueError(f"target and candidate must be (F, d) arrays, got {target.shape} and {candidate.shape}")
    own_arr = None if own is None else np.asarray(own, dtype=np.float64)[None]
    bits, stderr = estimate_voi_batch(target[None], own_arr, candidate[None], holdout=holdout, ridge=ridge,
                                      method=method, bias_correction=bias_correction)
    return float(bits[0]), float(stderr[0])


def estimate_voi_batch(target: np.ndarray, own: np.ndarray | None, candidate: np.ndarray, *,
                       valid: np.ndarray | None = None, holdout: float = 0.5, ridge: float = 1e-3,
                       method: str = "mi", bias_correction: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """VoI(c → v) for P pairs at once; pair p equals :func:`estimate_voi` on its valid samples (MODEL 8).

    Parameters
    ----------
    target : (P, F, d_y) float — y per pair, samples in chronological order along F.
    own : (P, F, d_x) float or None — x_v (None or d_x = 0: no own state).
    candidate : (P, F, d_c) float — x_c.
    valid : (P, F) bool or None — which samples exist (e.g. windows that are not full yet). Samples with a
        non-finite entry are treated as invalid too. The fit/hold-out split is per pair, chronological among
        that pair's valid samples.
    holdout, ridge, method, bias_correction : as in :func:`estimate_voi`.

    Returns
    -------
    bits : (P,) float64 [bit]; stderr : (P,) float64 [bit], ∞ where a pair has too few samples.
    """
    target = np.asarray(target, dtype=np.float64)
    candidate = np.asarray(candidate, dtype=np.float64)
    if target.ndim != 3 or candidate.ndim != 3 or target.shape[:2] != candidate.shape[:2]:
        raise ValueError(f"target and candidate must be (P, F, d) arrays with equal P and F, got {target.shape}"
                         f" and {candidate.shape}")
    n_pairs, window = target.shape[:2]
    own = np.zeros((n_pairs, window, 0)) if own is None else np.asarray(own, dtype=np.float64)
    if own.ndim != 3 or own.shape[:2] != target.shape[:2]:
        raise ValueError(f"own must be a (P, F, d_x) array with P, F = {target.shape[:2]}, got {own.shape}")
    if not 0.0 < holdout < 1.0:
        raise ValueError(f"holdout must be in (0, 1), got {holdout}")
    if window == 0:
        return np.zeros(n_pairs), np.full(n_pairs, np.inf)
    own_dim, cand_dim = own.shape[2], candidate.shape[2]
    n_cols = own_dim + cand_dim + target.shape[2]
    augmented = np.empty((n_pairs, window + 1, n_cols + 1))
    samples = augmented[:, :window, :n_cols]
    samples[:, :, :own_dim] = own
    samples[:, :, own_dim:own_dim + cand_dim] = candidate
    samples[:, :, own_dim + cand_dim:] = target
    ok = np.isfinite(samples).all(axis=2)
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != (n_pairs, window):
            raise ValueError(f"valid must have shape {(n_pairs, window)}, got {valid.shape}")
        ok &= valid
    all_ok = bool(ok.all())
    samples -= samples[np.arange(n_pairs), np.argmax(ok, axis=1)][:, None, :]
    if not all_ok:
        samples[~ok] = 0.0
    augmented[:, :window, n_cols] = ok
    augmented[:, window] = 0.0
    chronological = (np.broadcast_to(np.arange(window), ok.shape) if all_ok
                     else np.argsort(~ok, axis=1, kind="stable"))
    n_fit, n_hold = holdout_split(ok.sum(axis=1), holdout)
    fit_pos = _block_positions(chronological, 0, n_fit, window)
    hold_pos = _block_positions(chronological, n_fit, n_hold, window)
    flat = augmented.reshape(-1, n_cols + 1)
    row0 = (np.arange(n_pairs) * (window + 1))[:, None]
    return estimate_blocks(np.take(flat, row0 + fit_pos, axis=0), np.take(flat, row0 + hold_pos, axis=0), n_hold,
                           own_dim, cand_dim, ridge=ridge, method=method, bias_correction=bias_correction)


def _block_positions(chronological: np.ndarray, start: np.ndarray | int, count: np.ndarray,
                     pad_position: int) -> np.ndarray:
    """(P, max count) sample positions of ranks start … start + count − 1, padded with ``pad_position``."""
    width = int(count.max(initial=0))
    j = np.arange(width)
    rank = np.minimum(np.asarray(start)[..., None] + j, chronological.shape[1] - 1)
    rank = np.broadcast_to(rank, (chronological.shape[0], width))
    pos = np.take_along_axis(chronological, rank, axis=1)
    return np.where(j < count[:, None], pos, pad_position)


def estimate_blocks(fit_block: np.ndarray, hold_block: np.ndarray, n_hold: np.ndarray, own_dim: int,
                    cand_dim: int, *, ridge: float = 1e-3, method: str = "mi",
                    bias_correction: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The estimator on windows already split into a fit block and a held-out block (MODEL 8).

    This is the shared core of :func:`estimate_voi_batch` and :class:`~isac_cosim.voi.tracker.VoITracker`.

    Parameters
    ----------
    fit_block : (P, N_f, d_x + d_c + d_y + 1) float — rows [x_v | x_c | y | 1], the fit samples of each pair
        followed by padding rows that are exactly 0 (the last column counts the samples). Shift each pair's
        columns near its data (e.g. by one of its samples): the moments are accumulated uncentred.
    hold_block : (P, N_h, d_x + d_c + d_y + 1) float — the held-out samples, same layout and shift; rows
        j ≥ n_hold[p] may hold any finite values.
    n_hold : (P,) int — held-out samples per pair.
    own_dim, cand_dim : d_x and d_c.

    Returns ``(bits (P,), stderr (P,))`` as :func:`estimate_voi_batch`.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    n_pairs, _, n_aug = fit_block.shape
    n_cols = n_aug - 1
    target_dim = n_cols - own_dim - cand_dim
    if target_dim < 1:
        raise ValueError(f"blocks have {n_aug} columns, fewer than d_x + d_c + d_y + 1 = {own_dim + cand_dim + 2}")
    if n_pairs == 0:
        return np.zeros(0), np.zeros(0)
    with np.errstate(over="ignore", invalid="ignore"):
        return _estimate_blocks(fit_block, hold_block, n_hold, own_dim, cand_dim, ridge, method, bias_correction)


def _estimate_blocks(fit_block: np.ndarray, hold_block: np.ndarray, n_hold: np.ndarray, own_dim: int,
                     cand_dim: int, ridge: float, method: str, bias_correction: bool) -> tuple[np.ndarray, np.ndarray]:
    n_cols = fit_block.shape[2] - 1
    target_dim = n_cols - own_dim - cand_dim
    gram = fit_block.transpose(0, 2, 1) @ fit_block
    n_fit = gram[:, n_cols, n_cols]
    inv_n = 1.0 / np.maximum(n_fit, 1.0)
    mean = gram[:, :n_cols, n_cols] * inv_n[:, None]
    cov = gram[:, :n_cols, :n_cols] * inv_n[:, None, None]
    cov -= mean[:, :, None] * mean[:, None, :]
    n_hold = np.asarray(n_hold, dtype=np.float64)

    var = np.diagonal(cov, axis1=1, axis2=2)
    constant = var <= _CONSTANT_REL_VAR * mean**2
    scale = np.where(constant, 1.0, np.sqrt(np.abs(var)))
    standardized = cov / (scale[:, :, None] * scale[:, None, :])
    y_idx = np.arange(own_dim + cand_dim, n_cols)
    diagonal_load = np.where(constant, 1.0, max(ridge, RIDGE_MIN))
    diagonal_load[:, y_idx] = np.where(constant[:, y_idx], 1.0, VARIANCE_FLOOR)

    if method == "mi":
        num, den = _fit_nested(standardized, diagonal_load, own_dim, own_dim + cand_dim)
    else:
        num = _fit_separate(standardized, diagonal_load, np.arange(own_dim, own_dim + cand_dim), y_idx)
        den = _fit_separate(standardized, diagonal_load, np.arange(own_dim), y_idx)
    varying_y = ~constant[:, y_idx]
    num_whitening, num_logdet = _whitening(num, scale, mean, n_fit, y_idx, varying_y)
    den_whitening, den_logdet = _whitening(den, scale, mean, n_fit, y_idx, varying_y)

    whitened = hold_block @ np.concatenate([num_whitening, den_whitening], axis=2)
    np.square(whitened, out=whitened)
    half_sign = np.concatenate([np.full(target_dim, -0.5), np.full(target_dim, 0.5)])
    llr_nats = whitened @ half_sign + 0.5 * (den_logdet - num_logdet)[:, None]

    in_hold = np.arange(hold_block.shape[1]) < n_hold[:, None]
    usable = (n_fit >= min_fit_samples(own_dim, cand_dim, method)) & (n_hold >= 2)
    n_hold_safe = np.maximum(n_hold, 2.0)
    llr_nats = np.where(in_hold, llr_nats, 0.0)
    mean_nats = llr_nats.sum(axis=1) / n_hold_safe
    dev = np.where(in_hold, llr_nats - mean_nats[:, None], 0.0)
    var_nats = np.einsum("pf,pf->p", dev, dev) / (n_hold_safe - 1.0)
    if bias_correction:
        mean_nats = mean_nats + 0.5 * varying_y.sum(axis=1) * (_finite_sample_cost(num.dof, n_fit)
                                                         - _finite_sample_cost(den.dof, n_fit))
    stderr_nats = np.sqrt(var_nats / n_hold_safe)
    usable &= np.isfinite(mean_nats) & np.isfinite(stderr_nats)
    bits = np.where(usable, mean_nats / _LN2, 0.0)
    stderr = np.where(usable, stderr_nats / _LN2, np.inf)
    return bits, stderr


class _PenalisedFit(NamedTuple):
    """A ridge-fitted conditional Gaussian y | x in standardised units (MODEL 8).

    ``operator`` (P, d_y, D) maps a standardised, centred sample z = (u − μ)/s (all D columns; zeros for the
    columns the model does not use) to the whitened residual L_y⁻¹(y − ŷ) of the penalised residual covariance
    L_y L_yᵀ; ``logdet`` (P,) is log det L_y L_yᵀ; ``dof`` (P,) the effective number of coefficients q.
    """

    operator: np.ndarray
    logdet: np.ndarray
    dof: np.ndarray


def _fit_separate(standardized: np.ndarray, diagonal_load: np.ndarray, x_idx: np.ndarray,
                  y_idx: np.ndarray) -> _PenalisedFit:
    """y | x for the features ``x_idx``: one Cholesky factor L of the loaded joint covariance of [x, y].

    With L = [[L_xx, 0], [L_yx, L_yy]]: W = (L_yx L_xx⁻¹)ᵀ, the penalised residual covariance is L_yy L_yyᵀ,
    and the whitened residual is the y-rows of L⁻¹ applied to [x, y].
    """
    n_pairs, n_cols, _ = standardized.shape
    n_x = x_idx.size
    idx = np.concatenate([x_idx, y_idx])
    joint = standardized[:, idx[:, None], idx]
    joint[:, np.arange(idx.size), np.arange(idx.size)] += diagonal_load[:, idx]
    chol = _cholesky(joint)
    chol_inv = _lower_triangular_inverse(chol)
    operator = np.zeros((n_pairs, y_idx.size, n_cols))
    operator[:, :, idx] = chol_inv[:, n_x:, :]
    logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)[:, n_x:]).sum(axis=1)
    return _PenalisedFit(operator, logdet, _ridge_dof(chol_inv[:, :n_x, :n_x], diagonal_load[:, x_idx]))


def _fit_nested(standardized: np.ndarray, diagonal_load: np.ndarray, own_dim: int,
                n_features: int) -> tuple[_PenalisedFit, _PenalisedFit]:
    """y | x_v, x_c and y | x_v from one Cholesky factor of the joint covariance, columns [x_v, x_c, y].

    The leading block of L (and of L⁻¹) is the factor of x_v alone, and the own model's penalised residual
    covariance is Σ_v = L_y,rest L_y,restᵀ with L_y,rest the y-rows of L right of the x_v columns. Returns
    (full, own).
    """
    n_pairs, n_cols, _ = standardized.shape
    target_dim = n_cols - n_features
    joint = standardized.copy()
    joint[:, np.arange(n_cols), np.arange(n_cols)] += diagonal_load
    chol = _cholesky(joint)
    chol_inv = _lower_triangular_inverse(chol)
    full = _PenalisedFit(chol_inv[:, n_features:, :],
                         2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)[:, n_features:]).sum(axis=1),
                         _ridge_dof(chol_inv[:, :n_features, :n_features], diagonal_load[:, :n_features]))
    y_rest = chol[:, n_features:, own_dim:]
    own_chol = _cholesky(y_rest @ y_rest.transpose(0, 2, 1))
    own_chol_inv = _lower_triangular_inverse(own_chol)
    operator = np.zeros((n_pairs, target_dim, n_cols))
    operator[:, :, n_features:] = own_chol_inv
    if own_dim:
        operator[:, :, :own_dim] = -(own_chol_inv @ chol[:, n_features:, :own_dim]) @ chol_inv[:, :own_dim, :own_dim]
    own = _PenalisedFit(operator, 2.0 * np.log(np.diagonal(own_chol, axis1=1, axis2=2)).sum(axis=1),
                        _ridge_dof(chol_inv[:, :own_dim, :own_dim], diagonal_load[:, :own_dim]))
    return full, own


def _ridge_dof(chol_inv_xx: np.ndarray, load_x: np.ndarray) -> np.ndarray:
    """Effective coefficients q = tr((S + Λ)⁻¹ S) = q_nominal − Σ_j Λ_j [(S + Λ)⁻¹]_jj, from L_xx⁻¹ (P,)."""
    inv_diag = np.einsum("pij,pij->pj", chol_inv_xx, chol_inv_xx)
    return load_x.shape[1] - np.einsum("pj,pj->p", load_x, inv_diag)


def _whitening(fit: _PenalisedFit, scale: np.ndarray, mean: np.ndarray, n_fit: np.ndarray, y_idx: np.ndarray,
               varying_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Raw-unit whitening (P, D + 1, d_y) with Σ^{-½}(y − ŷ) = [sample, 1] @ whitening, and log det Σ (P,).

    Σ is the penalised residual covariance with its varying-target block (``varying_y`` (P, d_y)) scaled by
    n_fit/(n_fit − 1 − q) for the degrees of freedom. Constant targets are uncorrelated with everything, so
    the scaling acts row by row on the whitened residual.
    """
    n_pairs, target_dim, n_cols = fit.operator.shape
    dof_factor = np.maximum(n_fit, 1.0) / np.maximum(n_fit - 1.0 - fit.dof, 1.0)
    row_factor = np.where(varying_y, dof_factor[:, None], 1.0)
    operator = fit.operator / (np.sqrt(row_factor)[:, :, None] * scale[:, None, :])
    whitening = np.empty((n_pairs, n_cols + 1, target_dim))
    whitening[:, :n_cols] = operator.transpose(0, 2, 1)
    whitening[:, n_cols] = -np.einsum("pd,pkd->pk", mean, operator)
    logdet = fit.logdet + np.log(row_factor).sum(axis=1) + 2.0 * np.log(scale[:, y_idx]).sum(axis=1)
    return whitening, logdet


def _finite_sample_cost(dof: np.ndarray, n_fit: np.ndarray) -> np.ndarray:
    """Expected out-of-sample excess of q fitted coefficients, q/(n_fit − q − 1), per target dim (P,)."""
    return dof / np.maximum(n_fit - dof - 1.0, 1.0)


def _cholesky(spd: np.ndarray) -> np.ndarray:
    """Batched lower Cholesky factor of (P, d, d) matrices with unit-order diagonals.

    Matrices that rounding made indefinite are retried with a growing diagonal jitter (1e-12 … 1e-4).
    """
    jitter = 0.0
    while True:
        try:
            return np.linalg.cholesky(spd + jitter * np.eye(spd.shape[1]) if jitter else spd)
        except np.linalg.LinAlgError:
            if jitter >= 1e-4:
                raise
            jitter = 1e-12 if jitter == 0.0 else jitter * 100.0


def _lower_triangular_inverse(chol: np.ndarray) -> np.ndarray:
    """Inverse of a batch (P, d, d) of lower-triangular matrices by forward substitution, row by row."""
    size = chol.shape[1]
    inv = np.zeros_like(chol)
    diag = np.diagonal(chol, axis1=1, axis2=2)
    for i in range(size):
        if i:
            inv[:, i:i + 1, :i] = -(chol[:, i:i + 1, :i] @ inv[:, :i, :i]) / diag[:, i, None, None]
        inv[:, i, i] = 1.0 / diag[:, i]
    return inv
