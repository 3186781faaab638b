"""Beams under the per-RSU power constraint; zero-forcing nulls; mis-steered angle-MRT (MODEL 4, 12)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from isac_cosim.radio.beams import Beams, angle_mrt, csi_mrt, make_beams, project_power, zero_forcing
from isac_cosim.radio.geometry import pair_geometry
from isac_cosim.radio.slot import evaluate_slot
from radio_scenarios import road_scenario


def test_stream_gain_is_full_array_gain_at_per_ru_power() -> None:
    """CSI-MRT (and angle-MRT at the true u) deliver |ā(u)ᴴf|² = M·P_r/K toward the target: the echo SNR is the
    MODEL 6 formula with G resource elements, and Σ_k ‖f_rk‖² ≤ P_r."""
    sc = road_scenario(2, n_veh=30, n_ru=16, n_antennas=32)
    cfg = sc.config
    u = pair_geometry(sc.geometry).u
    for beams in (csi_mrt(), angle_mrt(u)):
        out = evaluate_slot(sc.geometry, beams, sc.allocation, cfg, np.random.default_rng(0))
        r, v = out.pair_rsu, out.pair_veh
        beta2 = cfg.wavelength_m**2 * cfg.rcs_m2 / ((4 * np.pi) ** 3 * out.d_m[r, v] ** 4)
        per_tone_gain = cfg.n_antennas * cfg.rsu_power_w / cfg.n_tones
        expect = cfg.n_antennas * out.G * beta2 * per_tone_gain / cfg.noise_tone_w
        np.testing.assert_allclose(out.snr_echo_tot, expect, rtol=1e-10)
    streams = sc.allocation.rho.sum(axis=1) @ np.eye(3)[np.maximum(sc.allocation.clusters, 0)].sum(axis=1)
    assert np.all(streams * cfg.rsu_power_w / cfg.n_resource_units <= cfg.rsu_power_w * (1 + 1e-12))


def test_power_scale_scales_echo_and_signal() -> None:
    sc = road_scenario(2, n_veh=30, n_ru=16)
    half = np.full(sc.steer_u.shape, 0.5)
    full = evaluate_slot(sc.geometry, csi_mrt(), sc.allocation, sc.config, np.random.default_rng(0))
    low = evaluate_slot(sc.geometry, csi_mrt(half), sc.allocation, sc.config, np.random.default_rng(0))
    np.testing.assert_allclose(low.snr_echo_tot, 0.5 * full.snr_echo_tot, rtol=1e-12)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        csi_mrt(np.full(sc.steer_u.shape, 1.5))


def test_angle_mrt_steered_at_a_null_sees_nothing() -> None:
    """Steering off by Δu = 2/M puts the target in the first null: no echo, no detection, infinite CRB."""
    sc = road_scenario(2, n_veh=30, n_ru=16, n_antennas=16)
    u = pair_geometry(sc.geometry).u
    out = evaluate_slot(sc.geometry, angle_mrt(u - 2.0 / 16), sc.allocation, sc.config, np.random.default_rng(0))
    assert np.all(out.snr_echo_tot < 1e-20) and not out.detected.any()
    with np.errstate(divide="ignore"):
        assert np.all(out.crb_u > 1e15)


def test_zero_forcing_nulls_other_rsus_victims() -> None:
    """ZF removes the leakage toward the vehicles other RSUs serve on the same RU (MODEL 12): never above the
    interference-free single-RSU SNR p·M·|α|²/σ², and, without noise, interference-free where MRT is
    interference-limited."""
    sc = road_scenario(3, n_rsu=4, n_veh=40, n_ru=8, cluster_size=1, max_demand=3, n_antennas=32)
    cfg = sc.config
    shared = sc.allocation.rho & (sc.allocation.rho.sum(axis=0) > 1)
    v, k = np.nonzero(shared)
    assert v.size > 5
    zf = evaluate_slot(sc.geometry, zero_forcing(), sc.allocation, cfg, np.random.default_rng(0))
    pg = pair_geometry(sc.geometry)
    r = sc.allocation.clusters[v, 0]
    amp2 = (cfg.wavelength_m / (4 * np.pi * pg.d_m[r, v])) ** 2
    bound = cfg.rsu_power_w / cfg.n_resource_units * cfg.n_antennas * amp2 / cfg.noise_ru_w
    assert np.all(zf.sinr[v, k] <= bound * (1 + 1e-9))
    quiet = dataclasses.replace(cfg, noise_figure_db=-200.0)
    zf_quiet = evaluate_slot(sc.geometry, zero_forcing(), sc.allocation, quiet, np.random.default_rng(0))
    mrt_quiet = evaluate_slot(sc.geometry, csi_mrt(), sc.allocation, quiet, np.random.default_rng(0))
    served = zf_quiet.sinr[v, k] > 0
    assert served.mean() > 0.5
    gain = zf_quiet.sinr[v, k][served] / mrt_quiet.sinr[v, k][served]
    assert np.median(gain) > 1e6 and np.all(mrt_quiet.sinr[v, k] < 1e7)


def test_project_power_and_make_beams() -> None:
    w = np.ones((2, 4, 8), complex)
    proj = project_power(w, 1.0)
    np.testing.assert_allclose(np.sum(np.abs(proj) ** 2, axis=(1, 2)), 1.0)
    assert np.allclose(project_power(w * 1e-3, 1.0), w * 1e-3)
    assert make_beams("single_rsu").kind == "csi_mrt" and make_beams("zf").coherent
    assert not make_beams("angle_mrt", steer_u=np.zeros((1, 1))).coherent
    with pytest.raises(ValueError, match="steer_u"):
        Beams("angle_mrt")
    with pytest.raises(ValueError, match="beam kind"):
        Beams("laser")
