"""Joint-transmission SINR against a symbol-level simulation, rate and the delivery test (MODEL 5)."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import Allocation
from isac_cosim.radio.beams import angle_mrt, csi_mrt
from isac_cosim.radio.channel import los_channel, ru_offsets_hz
from isac_cosim.radio.comms import deliverable_items, delivers
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry
from isac_cosim.radio.slot import evaluate_slot


def three_vehicles():
    """Two RSUs, K = 4, M = 8. RU 0: v0 (RSU 0) and v1 (RSU 1) interfere; RU 2: v2 served jointly by both."""
    cfg = RadioConfig(n_resource_units=4, n_antennas=8, rsu_power_dbm=10.0)
    geom = SlotGeometry([[0.0, -3.0, 15.0], [120.0, -3.0, 15.0]], [[1.0, 0, 0], [1.0, 0, 0]],
                        [[45.0, 2.0, 1.5], [70.0, 9.0, 1.5], [61.0, 5.0, 1.5]], np.zeros((3, 3)),
                        [True, True, True])
    rho = np.zeros((3, 4), bool)
    rho[0, 0] = rho[1, 0] = rho[2, 2] = True
    return cfg, geom, Allocation([[0, -1], [1, -1], [0, 1]], rho)


def test_sinr_equals_symbol_level_simulation() -> None:
    """Transmit unit-power QPSK through the explicit channels h_rvᵏ and CSI-MRT beams; the measured SINR of
    every entry (signal = |E[y s*]|², rest = E|y − ĝ s|²) equals MODEL 5's coherent formula within 2 %."""
    cfg, geom, alloc = three_vehicles()
    out = evaluate_slot(geom, csi_mrt(), alloc, cfg, np.random.default_rng(0))
    pg = pair_geometry(geom)
    freq = cfg.carrier_hz + ru_offsets_hz(cfg)
    rng = np.random.default_rng(42)
    n_sym = 200_000
    symbols = (rng.choice([-1.0, 1.0], (3, n_sym)) + 1j * rng.choice([-1.0, 1.0], (3, n_sym))) / np.sqrt(2)
    p = cfg.rsu_power_w / cfg.n_resource_units

    def h(r: int, v: int, k: int) -> np.ndarray:
        return los_channel(freq[k], pg.d_m[r, v], pg.u[r, v], cfg.wavelength_m, cfg.n_antennas)

    streams = {0: [(0, 0), (1, 1)], 2: [(0, 2), (1, 2)]}
    for k, served in streams.items():
        beams = {r: np.sqrt(p) * h(r, v, k) / np.linalg.norm(h(r, v, k)) for r, v in served}
        for v in {v for _, v in served}:
            y = sum(np.vdot(h(r, v, k), beams[r]) * symbols[s] for r, s in served)
            y = y + np.sqrt(cfg.noise_ru_w / 2) * (rng.standard_normal(n_sym) + 1j * rng.standard_normal(n_sym))
            g = np.mean(y * np.conj(symbols[v]))
            measured = abs(g) ** 2 / np.mean(np.abs(y - g * symbols[v]) ** 2)
            assert measured == pytest.approx(out.sinr[v, k], rel=0.02)
    assert 10 * np.log10(out.sinr[0, 0]) < 10 * np.log10(out.sinr[2, 2])


def test_coherent_beats_non_coherent_only_for_joint_transmission() -> None:
    """Single-RSU streams: coherent == non-coherent. Two-RSU JT with aligned phases: |a + b|² > |a|² + |b|²."""
    cfg, geom, alloc = three_vehicles()
    u = pair_geometry(geom).u
    coh = evaluate_slot(geom, angle_mrt(u, coherent=True), alloc, cfg, np.random.default_rng(0))
    non = evaluate_slot(geom, angle_mrt(u), alloc, cfg, np.random.default_rng(0))
    csi = evaluate_slot(geom, csi_mrt(), alloc, cfg, np.random.default_rng(0))
    np.testing.assert_allclose(coh.sinr[[0, 1], 0], non.sinr[[0, 1], 0], rtol=1e-12)
    a = cfg.wavelength_m / (4 * np.pi * pair_geometry(geom).d_m[:, 2])
    p = cfg.rsu_power_w / cfg.n_resource_units
    assert csi.sinr[2, 2] == pytest.approx(p * cfg.n_antennas * a.sum() ** 2 / cfg.noise_ru_w, rel=1e-12)
    assert non.sinr[2, 2] == pytest.approx(p * cfg.n_antennas * (a**2).sum() / cfg.noise_ru_w, rel=1e-12)


def test_rate_is_sum_of_ru_shannon_rates_for_cavs_only() -> None:
    cfg, geom, alloc = three_vehicles()
    geom = SlotGeometry(geom.rsu_pos_m, geom.rsu_axis, geom.veh_pos_m, geom.veh_vel_mps, [True, False, True])
    out = evaluate_slot(geom, csi_mrt(), alloc, cfg, np.random.default_rng(0))
    w = cfg.ru_bandwidth_hz
    assert out.rate_bps[0] == pytest.approx(w * np.log2(1 + out.sinr[0, 0]), rel=1e-14)
    assert out.rate_bps[1] == 0.0 and np.isfinite(out.sinr[1, 0])
    assert out.rate_bps[2] == pytest.approx(w * np.log2(1 + out.sinr[2, 2]), rel=1e-14)


def test_delivery_test_is_rate_times_slot_against_8000_bits_per_item() -> None:
    """delivers ⇔ δ·R ≥ 8·bsm_bytes·n (MODEL 5); deliverable_items is the largest such n."""
    slot = 0.01
    rate = np.array([0.0, 799_999.0, 800_000.0, 1_600_000.0, 1_599_999.9, 1e9])
    np.testing.assert_array_equal(delivers(rate, 1, slot), [False, False, True, True, True, True])
    np.testing.assert_array_equal(delivers(rate, 2, slot), [False, False, False, True, False, True])
    np.testing.assert_array_equal(deliverable_items(rate, slot), [0, 0, 1, 2, 1, 1250])
    rng = np.random.default_rng(0)
    rates = rng.uniform(0, 1e7, 2000)
    n = deliverable_items(rates, slot, 500)
    assert np.all(delivers(rates, n, slot, 500)) and not np.any(delivers(rates, n + 1, slot, 500))
