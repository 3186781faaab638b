"""Echo SNR, Cramér–Rao bounds, ML attainment, detection, noisy estimates and fusion (MODEL 6, MODEL 10)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.config import SPEED_OF_LIGHT_MPS, RadioConfig
from isac_cosim.radio import sensing
from isac_cosim.radio.allocation import Allocation
from isac_cosim.radio.beams import angle_mrt, csi_mrt
from isac_cosim.radio.channel import ru_offsets_hz, tone_offsets_hz
from isac_cosim.radio.geometry import SlotGeometry, position_covariance, position_gradients
from isac_cosim.radio.slot import evaluate_slot
from radio_scenarios import road_scenario

C = SPEED_OF_LIGHT_MPS


# --------------------------------------------------------------------------------------------- echo model
def echo_model(m: int, tones_hz: np.ndarray, tone_amp: np.ndarray, n_sym: int, t_sym: float, carrier_hz: float):
    """Phase derivatives and mean of y[m, n, i] = b·g_n·e^{jφ}, φ = −πmu − 4πf_n d/c + 4πf_c v i T/c (MODEL 6).

    Returns (k_u, k_d, k_v, g) broadcastable to (M, N, N_s): φ = k_u·u + k_d·d + k_v·v.
    """
    k_u = (-np.pi * np.arange(m))[:, None, None]
    k_d = (-4 * np.pi * tones_hz / C)[None, :, None]
    k_v = (4 * np.pi * carrier_hz * np.arange(n_sym) * t_sym / C)[None, None, :]
    return k_u, k_d, k_v, tone_amp[None, :, None]


def brute_force_crb(m: int, tones_hz: np.ndarray, tone_amp: np.ndarray, n_sym: int, t_sym: float,
                    carrier_hz: float, u: float, d: float, v: float, b: complex, sigma2: float) -> np.ndarray:
    """diag(J⁻¹)[:3] of the Slepian–Bangs FIM over (u, d, v, Re b, Im b), from element-wise derivatives."""
    k_u, k_d, k_v, g = echo_model(m, tones_hz, tone_amp, n_sym, t_sym, carrier_hz)
    mu = b * g * np.exp(1j * (k_u * u + k_d * d + k_v * v))
    shape = mu.shape
    derivs = [1j * k_u * mu, 1j * k_d * mu, 1j * k_v * mu, mu / b, 1j * mu / b]
    dmat = np.stack([np.broadcast_to(x, shape).ravel() for x in derivs], axis=1)
    fim = 2.0 / sigma2 * np.real(dmat.conj().T @ dmat)
    snr_tot = float(np.sum(np.abs(mu) ** 2) / sigma2)
    return np.diag(np.linalg.inv(fim))[:3], snr_tot


@pytest.mark.parametrize("rus,gains", [((2,), (1.0,)), ((1, 2), (1.0, 1.0)), ((0, 3), (1.0, 0.3)),
                                       ((0, 2, 3), (0.5, 1.0, 2.0))])
def test_closed_form_crbs_equal_brute_force_fim(rus: tuple[int, ...], gains: tuple[float, ...]) -> None:
    """CRB(u), CRB(d), CRB(v_r) closed forms == [J⁻¹]_ii of the brute-force FIM to 1e-8 (MODEL 6, MODEL 10).

    Small case: M = 6, K = 4 RUs of Q = 4 tones (the config's own frequency plan), N_s = 5. The tone set is a
    union of RUs (contiguous, a gap, uneven per-RU beam gains); B_rms² is the power-weighted variance
    Var_w(f_k) + Δf²(Q² − 1)/12. Tone frequencies enter as offsets from f_c: the common carrier phase is
    absorbed by the nuisance gain b exactly, and the offsets keep the brute-force FIM well conditioned.
    """
    cfg = RadioConfig(n_tones=16, n_resource_units=4, n_symbols=5, n_antennas=6)
    tones = np.concatenate([tone_offsets_hz(cfg, k) for k in rus])
    amp = np.repeat(np.sqrt(gains), cfg.tones_per_ru)
    sigma2, b = 2.0, 0.7 - 0.4j
    u, d, v = 0.37, 83.0, -12.0
    bf, snr = brute_force_crb(cfg.n_antennas, tones, amp, cfg.n_symbols, cfg.symbol_s, cfg.carrier_hz, u, d, v, b,
                              sigma2)
    gain_sum = np.sum(np.asarray(gains)) * abs(b) ** 2
    assert snr == pytest.approx(cfg.n_antennas * cfg.n_symbols * cfg.tones_per_ru * gain_sum / sigma2, rel=1e-12)
    centres = ru_offsets_hz(cfg)[list(rus)]
    w = np.asarray(gains) / np.sum(gains)
    brms2 = np.sum(w * (centres - np.sum(w * centres)) ** 2) + sensing.ru_bandwidth_rms2_hz2(cfg)
    assert brms2 == pytest.approx(sensing.tone_bandwidth_rms2_hz2(tones, amp**2), rel=1e-10)
    closed = [sensing.crb_u(snr, cfg.n_antennas), sensing.crb_range(snr, brms2),
              sensing.crb_radial_speed(snr, cfg)]
    np.testing.assert_allclose(closed, bf, rtol=1e-8)
    assert sensing.crb_theta(closed[0], u) == pytest.approx(closed[0] / (1 - u * u), rel=1e-15)


def test_single_tone_carries_no_range_information() -> None:
    cfg = RadioConfig(n_tones=64, n_resource_units=64)
    assert sensing.tone_bandwidth_rms2_hz2(tone_offsets_hz(cfg, 5)) == 0.0
    with np.errstate(divide="ignore"):
        assert sensing.crb_range(np.float64(100.0), np.float64(0.0)) == np.inf


# --------------------------------------------------------------------------------------------- ML attainment
def ml_linear_phase(z: np.ndarray, kappa: np.ndarray, grid: np.ndarray, newton: int = 6) -> np.ndarray:
    """argmax_ψ |Σ_n z_n e^{−jκ_n ψ}|² per row of z (draws, N): grid search then Newton steps."""
    steer = np.exp(-1j * np.outer(grid, kappa))
    psi = grid[np.argmax(np.abs(z @ steer.T), axis=1)]
    for _ in range(newton):
        e = np.exp(-1j * psi[:, None] * kappa)
        a0 = np.sum(z * e, axis=1)
        a1 = np.sum(-1j * kappa * z * e, axis=1)
        a2 = np.sum(-(kappa**2) * z * e, axis=1)
        grad = 2 * np.real(np.conj(a0) * a1)
        hess = 2 * (np.abs(a1) ** 2 + np.real(np.conj(a0) * a2))
        psi = psi - grad / hess
    return psi


def test_ml_estimator_attains_crb_at_30db() -> None:
    """ML MSE over 1000 draws is within 15 % of the CRB at SNR_tot = 30 dB, for u, d and v_r (MODEL 6, 10).

    The data are the full echo cube y[m, n, i] (M = 16, two adjacent RUs of Q = 8 tones, N_s = 14) with white
    noise. The Fisher matrix is diagonal (test above), so each parameter's bound is also its bound with the
    other two known; the ML estimator of each collapses the cube with the other two at their true values
    (the exact sufficient statistic) and maximises the 1-D periodogram (grid + Newton).
    """
    cfg = RadioConfig(n_tones=128, n_resource_units=16, n_symbols=14, n_antennas=16)
    tones = np.concatenate([tone_offsets_hz(cfg, k) for k in (7, 8)])
    m, n_sym = cfg.n_antennas, cfg.n_symbols
    k_u, k_d, k_v, _ = echo_model(m, tones, np.ones(tones.size), n_sym, cfg.symbol_s, cfg.carrier_hz)
    u, d, v = 0.31, 57.3, 8.4
    snr_tot, sigma2 = 1000.0, 1.0
    n_el = m * tones.size * n_sym
    b_abs = math.sqrt(snr_tot * sigma2 / n_el)
    rng = np.random.default_rng(20240611)
    n_draws = 1000
    phase = k_u * u + k_d * d + k_v * v
    b = b_abs * np.exp(2j * np.pi * rng.random(n_draws))
    noise = (rng.standard_normal((n_draws,) + phase.shape) + 1j * rng.standard_normal((n_draws,) + phase.shape))
    y = b[:, None, None, None] * np.exp(1j * phase) + math.sqrt(sigma2 / 2) * noise

    def collapse(keep: int, known: np.ndarray) -> np.ndarray:
        axes = tuple(a for a in (1, 2, 3) if a != keep)
        return np.sum(y * np.exp(-1j * known), axis=axes)

    z_u = collapse(1, k_d * d + k_v * v)
    z_d = collapse(2, k_u * u + k_v * v)
    z_v = collapse(3, k_u * u + k_d * d)
    est_u = ml_linear_phase(np.conj(z_u), -k_u.ravel(), np.linspace(-1, 1, 2001))
    est_d = ml_linear_phase(np.conj(z_d), -k_d.ravel(), np.linspace(d - 200, d + 200, 2001))
    est_v = ml_linear_phase(np.conj(z_v), -k_v.ravel(), np.linspace(v - 100, v + 100, 2001))
    brms2 = sensing.tone_bandwidth_rms2_hz2(tones)
    for est, truth, crb in ((est_u, u, sensing.crb_u(snr_tot, m)), (est_d, d, sensing.crb_range(snr_tot, brms2)),
                            (est_v, v, sensing.crb_radial_speed(snr_tot, cfg))):
        ratio = np.mean((est - truth) ** 2) / crb
        assert 0.85 <= ratio <= 1.15, ratio


# --------------------------------------------------------------------------------------------- MODEL 6 anchors
def single_vehicle(cfg: RadioConfig, d_m: float = 100.0, u: float = 0.5) -> SlotGeometry:
    """One RSU at (0, 0, 15) with axis +x, one vehicle at 3-D distance d and direction cosine u (z = 1.5)."""
    dz = 1.5 - 15.0
    y = math.sqrt(d_m**2 * (1 - u * u) - dz**2)
    return SlotGeometry([[0.0, 0.0, 15.0]], [[1.0, 0.0, 0.0]], [[d_m * u, y, 1.5]], [[-20.0, 0.0, 0.0]], [False])


def anchor(cfg: RadioConfig, rus: list[int]):
    geom = single_vehicle(cfg)
    rho = np.zeros((1, cfg.n_resource_units), bool)
    rho[0, rus] = True
    return evaluate_slot(geom, csi_mrt(), Allocation([[0]], rho), cfg, np.random.default_rng(0))


def test_model6_plausibility_anchors() -> None:
    """MODEL 6: 100 m, u = 0.5, MRT, defaults: 16 contiguous tones → SNR_tot ≈ 18 dB, std θ ≈ 0.20°,
    std d ≈ 3.7 m; the same 16 tones as a comb over the band → std d ≈ 0.06 m.

    Hand check: |β|² = λ²σ/((4π)³d⁴) = 5.78e-15, per-tone MRT gain M·P_r/N = 6.24e-3 W, G = 16·14 = 224,
    SNR_tot = 32·224·5.78e-15·6.24e-3/3.82e-15 = 67.7 (18.3 dB); CRB(θ) = 6/(π²·1023·67.7)/0.75 → 0.196°;
    B_rms² = Δf²(16² − 1)/12 = 3.06e11 Hz² → std d = 3.71 m; a comb of 16 tones 64Δf apart has
    B_rms² = (64Δf)²·255/12 = 1.25e15 Hz² → std d = 0.058 m. Contiguous: K = 64, one RU of Q = 16 tones;
    comb: K = 1024 (Q = 1), 16 RUs every 64th.
    """
    one_ru = anchor(RadioConfig(), [31])
    assert one_ru.G[0] == 224
    assert 10 * np.log10(one_ru.snr_echo_tot[0]) == pytest.approx(18.3, abs=0.1)
    assert np.rad2deg(np.sqrt(one_ru.crb_theta_rad2[0])) == pytest.approx(0.196, abs=0.005)
    assert np.sqrt(one_ru.crb_d_m2[0]) == pytest.approx(3.71, abs=0.03)
    assert not one_ru.detected[0]
    comb = anchor(RadioConfig(n_resource_units=1024), list(range(32, 1024, 64)))
    assert comb.G[0] == 224
    assert comb.snr_echo_tot[0] == pytest.approx(one_ru.snr_echo_tot[0], rel=1e-9)
    assert np.sqrt(comb.crb_d_m2[0]) == pytest.approx(0.058, abs=0.002)
    contiguous = anchor(RadioConfig(n_resource_units=1024), list(range(500, 516)))
    assert contiguous.crb_d_m2[0] == pytest.approx(one_ru.crb_d_m2[0], rel=1e-9)


# --------------------------------------------------------------------------------------------- detection, noise
def test_detection_rule_at_20db() -> None:
    """SNR_tot below 20 dB: not detected, no estimate; at or above: detected (MODEL 6)."""
    cfg = RadioConfig()
    snr_one = anchor(cfg, [3]).snr_echo_tot[0]
    two = anchor(cfg, [3, 4])
    assert 10 * np.log10(snr_one) < 20 < 10 * np.log10(two.snr_echo_tot[0])
    assert two.detected[0] and np.isfinite(two.d_hat_m[0]) and two.est_valid[0]
    one = anchor(cfg, [3])
    assert not one.detected[0] and np.isnan(one.d_hat_m[0]) and np.isnan(one.u_hat[0]) and not one.est_valid[0]
    threshold_cfg = RadioConfig(detection_snr_db=float(10 * np.log10(snr_one)) - 1e-9)
    assert anchor(threshold_cfg, [3]).detected[0]


def test_estimate_sample_covariance_matches_crb_plus_floor() -> None:
    """Over 300 slots × ~110 detected pairs, (estimate − truth)/√(CRB + floor²) is N(0, 1) in d, u and v_r,
    uncorrelated between them, and each pair's own sample variance is within chi-square bounds (MODEL 6)."""
    sc = road_scenario(5, n_rsu=4, n_veh=80, n_ru=64, cluster_size=1, max_demand=6, n_antennas=32)
    rng = np.random.default_rng(11)
    beams = angle_mrt(sc.steer_u)
    z = []
    for _ in range(300):
        out = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, rng)
        det = out.detected & np.isfinite(out.d_hat_m)
        r, v = out.pair_rsu[det], out.pair_veh[det]
        z.append(np.stack([(out.d_hat_m[det] - out.d_m[r, v]) / np.sqrt(out.var_d_m2[det]),
                           (out.u_hat[det] - out.u[r, v]) / np.sqrt(out.var_u[det]),
                           (out.vr_hat_mps[det] - out.v_r_mps[r, v]) / np.sqrt(out.var_vr_m2ps2[det])], axis=-1))
    z = np.stack(z)
    n_slots, n_pairs, _ = z.shape
    assert n_pairs >= 50
    pooled = z.reshape(-1, 3)
    n = pooled.shape[0]
    np.testing.assert_allclose(pooled.mean(axis=0), 0.0, atol=5 / math.sqrt(n))
    np.testing.assert_allclose(pooled.var(axis=0), 1.0, atol=5 * math.sqrt(2 / n))
    corr = np.corrcoef(pooled.T)
    np.testing.assert_allclose(corr[np.triu_indices(3, 1)], 0.0, atol=5 / math.sqrt(n))
    per_pair = (z**2).mean(axis=0)
    bound = 6 * math.sqrt(2 / n_slots)
    assert np.all(np.abs(per_pair - 1.0) < bound), np.abs(per_pair - 1).max()


def test_fused_position_covariance_matches_monte_carlo() -> None:
    """The fused position estimate's error has the covariance est_cov_xy_m2 (MODEL 2 Jacobian, MODEL 6 fusion):
    mean squared Mahalanobis distance ≈ 2 (two degrees of freedom), and fusing two RSUs never loses precision."""
    sc = road_scenario(8, n_rsu=2, n_veh=30, n_ru=32, max_demand=4, n_antennas=32, road_m=300.0)
    rng = np.random.default_rng(2)
    beams = csi_mrt()
    truth = sc.geometry.veh_pos_m[:, :2]
    maha = []
    for _ in range(300):
        out = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, rng)
        ok = np.flatnonzero(out.est_valid)
        err = out.est_xy_m[ok] - truth[ok]
        maha.append(np.einsum("pi,pij,pj->p", err, np.linalg.inv(out.est_cov_xy_m2[ok]), err))
    maha = np.concatenate(maha)
    assert maha.size > 2000
    assert maha.mean() == pytest.approx(2.0, abs=0.1)
    out = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, rng)
    fused_twice = 0
    for v in np.flatnonzero(out.est_valid):
        pairs = np.flatnonzero((out.pair_veh == v) & out.detected)
        if pairs.size == 2:
            fused_twice += 1
            r = out.pair_rsu[pairs]
            diff = sc.geometry.veh_pos_m[v] - sc.geometry.rsu_pos_m[r]
            single = position_covariance(out.d_m[r, v], out.u[r, v], diff[:, 1], out.var_d_m2[pairs],
                                         out.var_u[pairs], np.tile([1.0, 0.0], (2, 1)))
            for cov in single:
                assert np.linalg.eigvalsh(cov - out.est_cov_xy_m2[v]).min() >= -1e-9 * np.trace(cov)
    assert fused_twice >= 5


def test_fusion_is_inverse_covariance_weighting() -> None:
    """fuse_positions == Λ⁻¹ Σ Λ_p x_p with Λ_p = (J diag(var) Jᵀ)⁻¹, the MODEL 2 covariance inverted; a pair
    without information (info = 0, NaN estimate) is ignored."""
    rng = np.random.default_rng(4)
    n = 5
    d = rng.uniform(20, 200, n)
    u = rng.uniform(-0.9, 0.9, n)
    sign = rng.choice([-1.0, 1.0], n)
    axis = np.tile([[1.0, 0.0]], (n, 1))
    dz = -13.5
    s = d * u
    q_abs = np.sqrt(d**2 * (1 - u**2) - dz**2)
    q = sign * q_abs
    diff = np.stack([s, q], axis=1)
    var_d, var_u = rng.uniform(0.01, 1, n), rng.uniform(1e-6, 1e-4, n)
    xy = diff + rng.normal(0, 0.3, (n, 2)) + 100.0
    veh = np.array([0, 0, 1, 1, 1])
    gd, gu = position_gradients(diff, d, u, axis)
    info_d, info_u = 1 / var_d, 1 / var_u
    info_d[3] = info_u[3] = 0.0
    xy[3] = np.nan
    est, cov, valid = sensing.fuse_positions(veh, xy, gd, gu, info_d, info_u, np.full((n, 2), 90.0), 3)
    covs = position_covariance(d, u, q, var_d, var_u, axis)
    for v in (0, 1):
        sel = np.flatnonzero((veh == v) & (info_d > 0))
        info = sum(np.linalg.inv(covs[p]) for p in sel)
        expect_cov = np.linalg.inv(info)
        expect = expect_cov @ sum(np.linalg.inv(covs[p]) @ xy[p] for p in sel)
        np.testing.assert_allclose(cov[v], expect_cov, rtol=1e-9)
        np.testing.assert_allclose(est[v], expect, rtol=1e-12)
    assert valid.tolist() == [True, True, False] and np.isnan(est[2]).all()
