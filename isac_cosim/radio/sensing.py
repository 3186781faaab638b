"""ISAC echo, echo SNR, Cramér–Rao bounds, detection, noisy estimates and fusion (MODEL 6).

Echo model behind the bounds (per RSU–vehicle pair, Swerling-0 point target, unknown complex gain b):

    y[m, n, i] = b · e^{−jπ m u} · e^{−j2π f_n 2d/c} · e^{+j2π (2 v_r f_c/c) i T_sym} + w,   w ~ CN(0, σ²_tone),

m < M_r receive elements, n over the tones 𝓣_rv (with per-tone transmit gains), i < N_s symbols. The transmit
beam gain toward the target is part of b. The phase of y is separable in (u, d, v_r) and the weights factor,
so once b is profiled out the Fisher matrix is diagonal and the bounds are the closed forms of MODEL 6:

    CRB(u)   = 6 / (π² (M_r² − 1) SNR_tot)        CRB(θ) = CRB(u) / (1 − u²)
    CRB(d)   = c² / (32 π² B_rms² SNR_tot)         B_rms² = power-weighted variance of the used tone frequencies
    CRB(v_r) = λ² / (32 π² T_rms² SNR_tot)         T_rms² = T_sym² (N_s² − 1)/12

With RUs of Q contiguous tones and one beam per RU, B_rms² = Var_w(f_k over the used RUs) + Δf²(Q² − 1)/12,
the weights being the per-RU beam gains (all equal for MRT at constant power, which is MODEL 6's formula).
"""

from __future__ import annotations

import numpy as np

from isac_cosim.config import SPEED_OF_LIGHT_MPS, RadioConfig


def echo_beta2(d_m: np.ndarray | float, wavelength_m: float, rcs_m2: float) -> np.ndarray:
    """|β|² = λ² σ_RCS / ((4π)³ d⁴), the two-way radar equation per element pair (MODEL 6); shape of d_m."""
    d2 = np.asarray(d_m, dtype=np.float64) ** 2
    return wavelength_m**2 * rcs_m2 / ((4.0 * np.pi) ** 3 * d2 * d2)


def echo_snr_tot(beta2: np.ndarray | float, gain_sum: np.ndarray | float, config: RadioConfig) -> np.ndarray:
    """SNR_tot = M_r · N_s · |β|² · Σ_k |ā(u)ᴴ f_rk|² / σ²_tone (MODEL 6).

    gain_sum (P,) is the sum over the pair's RUs of the per-RU beam gain |ā(u)ᴴ f_rk|² [W]; each RU carries Q
    tones of gain |ā(u)ᴴ f_rk|²/Q, so for equal RUs this is M_r·G·|β|²·|ā(u)ᴴ f_tone|²/σ²_tone with G = |𝓣|·N_s.
    """
    return np.asarray(config.n_antennas * config.n_symbols * beta2 * gain_sum / config.noise_tone_w)


def ru_bandwidth_rms2_hz2(config: RadioConfig) -> float:
    """Within-RU tone-frequency variance Δf²(Q² − 1)/12 [Hz²] (MODEL 6)."""
    q = config.tones_per_ru
    return config.tone_spacing_hz**2 * (q * q - 1) / 12.0


def time_rms2_s2(config: RadioConfig) -> float:
    """T_rms² = T_sym² (N_s² − 1)/12 [s²] (MODEL 6)."""
    n = config.n_symbols
    return config.symbol_s**2 * (n * n - 1) / 12.0


def crb_u(snr_tot: np.ndarray, n_antennas: int) -> np.ndarray:
    """CRB(u) = 6 / (π² (M_r² − 1) SNR_tot) (MODEL 6)."""
    return 6.0 / (np.pi**2 * (n_antennas**2 - 1) * snr_tot)


def crb_theta(crb_u_: np.ndarray, u: np.ndarray) -> np.ndarray:
    """CRB(θ) = CRB(u) / (1 − u²) [rad²] (MODEL 6); inf at endfire."""
    return crb_u_ / (1.0 - u * u)


def crb_range(snr_tot: np.ndarray, brms2_hz2: np.ndarray) -> np.ndarray:
    """CRB(d) = c² / (32 π² B_rms² SNR_tot) [m²] (MODEL 6)."""
    return SPEED_OF_LIGHT_MPS**2 / (32.0 * np.pi**2 * brms2_hz2 * snr_tot)


def crb_radial_speed(snr_tot: np.ndarray, config: RadioConfig) -> np.ndarray:
    """CRB(v_r) = λ² / (32 π² T_rms² SNR_tot) [m²/s²] (MODEL 6)."""
    return config.wavelength_m**2 / (32.0 * np.pi**2 * time_rms2_s2(config) * snr_tot)


def crbs(snr_tot: np.ndarray, brms2_hz2: np.ndarray, u: np.ndarray, config: RadioConfig
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(CRB(u), CRB(θ) [rad²], CRB(d) [m²], CRB(v_r) [m²/s²]), each (P,); inf where SNR_tot = 0 (MODEL 6)."""
    cu = crb_u(snr_tot, config.n_antennas)
    return cu, crb_theta(cu, u), crb_range(snr_tot, brms2_hz2), crb_radial_speed(snr_tot, config)


def tone_bandwidth_rms2_hz2(freq_hz: np.ndarray, weight: np.ndarray | None = None) -> float:
    """B_rms² of an explicit tone set: the (weighted) variance of its frequencies [Hz²]; for tests/references.

    Frequencies are taken relative to the first, so a single tone gives exactly 0 (no range information).
    """
    f = np.asarray(freq_hz, dtype=np.float64)
    f = f - f[0]
    w = np.ones_like(f) if weight is None else np.asarray(weight, dtype=np.float64)
    mean = np.sum(w * f) / np.sum(w)
    return float(np.sum(w * (f - mean) ** 2) / np.sum(w))


def detection_threshold(config: RadioConfig) -> float:
    """Linear SNR_tot below which the target is not detected (MODEL 6: 20 dB)."""
    return 10.0 ** (config.detection_snr_db / 10.0)


def estimate_variances(crb_u_: np.ndarray, crb_theta_: np.ndarray, crb_d: np.ndarray, crb_vr: np.ndarray,
                       u: np.ndarray, config: RadioConfig) -> tuple[np.ndarray, ...]:
    """Estimate variances CRB + floor² (MODEL 6), all (P,): (var_u, var_theta_rad2, var_d_m2, var_vr_m2ps2).

    The angle floor is on θ; a ULA estimates u = cos θ, so its floor is floor_θ²·(1 − u²) (du = −sin θ dθ).
    """
    floor_theta2 = np.deg2rad(config.floor_angle_deg) ** 2
    var_u = crb_u_ + floor_theta2 * (1.0 - u * u)
    var_theta = crb_theta_ + floor_theta2
    var_d = crb_d + config.floor_range_m**2
    var_vr = crb_vr + config.floor_speed_mps**2
    return var_u, var_theta, var_d, var_vr


def fuse_positions(veh: np.ndarray, xy_m: np.ndarray, grad_d: np.ndarray, grad_u: np.ndarray, info_d: np.ndarray,
                   info_u: np.ndarray, origin_xy_m: np.ndarray, n_vehicles: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse-covariance fusion of per-pair xy estimates of the same vehicle (MODEL 2, 6).

    Pair p carries the information Λ_p = ∇d ∇dᵀ·info_d + ∇u ∇uᵀ·info_u with info = 1/var (0: no estimate), the
    inverse of J·diag(var_d, var_u)·Jᵀ (see :func:`geometry.position_gradients`). Λ_v = Σ_p Λ_p and
    x_v = Λ_v⁻¹ Σ_p Λ_p x_p, summed relative to a point near the vehicle (``origin_xy_m`` of one of its pairs,
    e.g. the RSU), which keeps the sums well conditioned.
    veh: (P,) vehicle of each pair; xy_m, grad_d, grad_u, origin_xy_m: (P, 2) (xy_m may be NaN where info = 0);
    info_d, info_u: (P,). Returns (est_xy_m (V, 2), est_cov_xy_m2 (V, 2, 2), est_valid (V,) bool), NaN where a
    vehicle has no (bounded) estimate.
    """
    origin = np.zeros((n_vehicles, 2))
    origin[veh[::-1]] = origin_xy_m[::-1]
    local = np.where((info_d > 0)[:, None], xy_m - origin.take(veh, axis=0), 0.0)
    lx, ly = local[:, 0], local[:, 1]
    dx, dy, ux, uy = grad_d[:, 0], grad_d[:, 1], grad_u[:, 0], grad_u[:, 1]
    wdx, wux = info_d * dx, info_u * ux
    l00 = wdx * dx + wux * ux
    l01 = wdx * dy + wux * uy
    l11 = info_d * dy * dy + info_u * uy * uy
    la = np.bincount(veh, weights=l00, minlength=n_vehicles)
    lb = np.bincount(veh, weights=l01, minlength=n_vehicles)
    lc = np.bincount(veh, weights=l11, minlength=n_vehicles)
    ex = np.bincount(veh, weights=l00 * lx + l01 * ly, minlength=n_vehicles)
    ey = np.bincount(veh, weights=l01 * lx + l11 * ly, minlength=n_vehicles)
    det = la * lc - lb * lb
    valid = det > 0.0
    inv_det = 1.0 / np.where(valid, det, np.nan)
    sa, sb, sc = lc * inv_det, -lb * inv_det, la * inv_det
    cov = np.empty((n_vehicles, 2, 2))
    cov[:, 0, 0] = sa
    cov[:, 1, 1] = sc
    cov[:, 0, 1] = cov[:, 1, 0] = sb
    est = np.empty((n_vehicles, 2))
    est[:, 0] = origin[:, 0] + sa * ex + sb * ey
    est[:, 1] = origin[:, 1] + sb * ex + sc * ey
    return est, cov, valid


MIN_LOS_COSINE = 0.05
"""Radial speeds whose line of sight is this close to perpendicular to the direction of travel give no speed."""


def speed_along(pair_veh: np.ndarray, vr_hat_mps: np.ndarray, var_vr_m2ps2: np.ndarray, los_cosine: np.ndarray,
                n_vehicles: int) -> tuple[np.ndarray, np.ndarray]:
    """Speed along a known direction of travel from the radial speeds several RSUs measured (MODEL 2, 6).

    A vehicle moving at ϑ along unit direction h has radial (closing) speed v_r = −ϑ·c toward an RSU, c = hᵀℓ the
    cosine between h and the unit line of sight ℓ from the RSU. Each pair gives ϑ̂ = −v̂_r/c with variance
    var/c²; pairs with |c| < :data:`MIN_LOS_COSINE` give nothing. The pairs of a vehicle are fused by inverse
    variance. pair_veh, vr_hat_mps, var_vr_m2ps2, los_cosine: (P,); returns (ϑ̂ (V,), var (V,)), 0 and +inf for
    vehicles without a usable pair.
    """
    usable = np.abs(los_cosine) >= MIN_LOS_COSINE
    w = np.where(usable, los_cosine**2 / var_vr_m2ps2, 0.0)
    s = np.where(usable, -vr_hat_mps / np.where(usable, los_cosine, 1.0), 0.0)
    wsum = np.bincount(pair_veh, weights=w, minlength=n_vehicles)
    speed = np.bincount(pair_veh, weights=w * s, minlength=n_vehicles) / np.maximum(wsum, 1e-300)
    has = wsum > 0
    return np.where(has, speed, 0.0), np.where(has, 1.0 / np.maximum(wsum, 1e-300), np.inf)


def fused_bound(pair_veh: np.ndarray, crb: np.ndarray, n_vehicles: int) -> np.ndarray:
    """The bound of the inverse-variance fusion of a vehicle's pairs, 1/Σ_p 1/CRB_p (MODEL 6); (V,), +inf where
    a vehicle has no pair. pair_veh, crb: (P,)."""
    with np.errstate(divide="ignore"):
        return 1.0 / np.bincount(pair_veh, weights=1.0 / crb, minlength=n_vehicles)


def detection_range_m(config: RadioConfig, n_rus: int) -> float:
    """The largest 3-D distance at which a matched angle-MRT beam at full per-RU power P_r/K on ``n_rus`` RUs still
    detects a target (SNR_tot ≥ the detection threshold, MODEL 6): SNR_tot ∝ d⁻⁴, so
    d = (SNR_tot(1 m)/threshold)^{1/4}. The RSUs' coverage for acquiring and sensing HDVs."""
    gain = n_rus * config.rsu_power_w / config.n_resource_units * config.n_antennas
    snr_at_1m = float(echo_snr_tot(echo_beta2(1.0, config.wavelength_m, config.rcs_m2), gain, config))
    return (snr_at_1m / detection_threshold(config)) ** 0.25
