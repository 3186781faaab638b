"""Sensing overlays and the liu_lite power split (MODEL 12): reference equality, closed forms, symbol level."""

from __future__ import annotations

import numpy as np
import pytest
from test_radio_slot import assert_outcomes_equal

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import Allocation
from isac_cosim.radio.array import dirichlet_gain, steering_vector
from isac_cosim.radio.beams import Beams, angle_mrt, csi_mrt, project_power, raw_beams, zero_forcing
from isac_cosim.radio.channel import los_channel, ru_offsets_hz
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry
from isac_cosim.radio.overlay import SensingOverlay, liu_power_split, liu_share
from isac_cosim.radio.sensing import echo_beta2
from isac_cosim.radio.slot import evaluate_slot
from isac_cosim.testing.radio_reference import reference_slot
from radio_scenarios import random_overlay, road_scenario


def overlay_cases():
    rng = np.random.default_rng(17)
    out = []
    for seed, kw, n_ov in ((1, {}, 14), (2, dict(pattern="comb", n_ru=32), 40), (3, dict(cluster_size=1, n_rsu=4), 20),
                           (4, dict(n_veh=25, n_ru=8, max_demand=5), 24)):
        sc = road_scenario(seed, **kw)
        n_rsu, n_veh = sc.steer_u.shape
        scale = rng.uniform(0.2, 1.0, (n_rsu, n_veh))
        weights = rng.standard_normal((n_rsu, sc.config.n_resource_units, sc.config.n_antennas)) * (1 + 1j)
        weights = 0.5 * project_power(weights, sc.config.rsu_power_w)
        ov = random_overlay(sc, seed, n_ov)
        beams = [angle_mrt(sc.steer_u), angle_mrt(sc.steer_u, scale, coherent=True), csi_mrt(scale), zero_forcing(),
                 raw_beams(weights), raw_beams(weights, coherent=False)]
        out += [pytest.param(sc, b, ov, id=f"s{seed}-{b.kind}-{'coh' if b.coherent else 'noncoh'}") for b in beams]
    return out


@pytest.mark.parametrize("sc,beams,overlay", overlay_cases())
def test_overlay_vectorised_equals_plain_loop_reference(sc, beams: Beams, overlay: SensingOverlay) -> None:
    """With sensing beams on busy and idle cells (targets served there or not, shares 0 … 1), evaluate_slot ==
    reference_slot to rtol 1e-9, every beam kind and both combinings (MODEL 10, 12)."""
    got = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(5), overlay=overlay)
    want = reference_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(5), overlay=overlay)
    plain = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(5))
    assert got.pair_rsu.size > plain.pair_rsu.size
    assert_outcomes_equal(got, want)


def test_empty_overlay_is_the_plain_slot() -> None:
    sc = road_scenario(1)
    none = SensingOverlay(np.zeros(0, int), np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros(0))
    for beams in (angle_mrt(sc.steer_u), csi_mrt()):
        a = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(3))
        b = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(3), overlay=none)
        assert_outcomes_equal(b, a, rtol=0.0)


def two_rsu_link(share: float = 0.3):
    """RSU 0 serves CAV c (row 0) on RU 1 and aims a sensing beam at HDV t (row 1, no RUs); RSU 1 serves CAV
    v (row 2) on RU 1, an interferer of c and a victim of both of RSU 0's beams. K = 4, M = 16."""
    cfg = RadioConfig(n_resource_units=4, n_antennas=16, rsu_power_dbm=10.0)
    geom = SlotGeometry([[0.0, -3.0, 15.0], [200.0, -3.0, 15.0]], [[1.0, 0, 0], [1.0, 0, 0]],
                        [[60.0, 2.0, 1.5], [90.0, 9.0, 1.5], [140.0, 5.0, 1.5]],
                        [[20.0, 0, 0], [-15.0, 0, 0], [25.0, 0, 0]], [True, False, True])
    rho = np.zeros((3, 4), bool)
    rho[0, 1] = rho[2, 1] = True
    alloc = Allocation([[0], [0], [1]], rho)
    pg = pair_geometry(geom)
    steer = pg.u + np.array([[0.004, -0.003, 0.002], [0.001, 0.002, -0.003]])
    overlay = SensingOverlay([0], [1], [1], [share], [pg.u[0, 1] + 0.005])
    return cfg, geom, alloc, pg, steer, overlay


def test_overlay_closed_forms_on_a_hand_made_link() -> None:
    """MODEL 12: SINR_c = p_c|α_c|²g_cc/(p_s|α_c|²g_cs + I + σ²); the interferer's victim sees both beams of RSU 0
    in power; the target is a sensed pair on one RU lit by p_c g_tc + p_s g_ts; c's echo by p_c g_cc + p_s g_cs."""
    cfg, geom, alloc, pg, steer, overlay = two_rsu_link(0.3)
    out = evaluate_slot(geom, angle_mrt(steer), alloc, cfg, np.random.default_rng(0), overlay=overlay)
    m, p = cfg.n_antennas, cfg.rsu_power_w / cfg.n_resource_units
    p_c, p_s, u_s = 0.7 * p, 0.3 * p, overlay.steer_u[0]
    a2 = (cfg.wavelength_m / (4 * np.pi * pg.d_m)) ** 2
    g = lambda r, v, toward: dirichlet_gain(pg.u[r, v] - toward, m)  # noqa: E731
    i_c = a2[1, 0] * p * g(1, 0, steer[1, 2])
    sinr_c = p_c * a2[0, 0] * g(0, 0, steer[0, 0]) / (p_s * a2[0, 0] * g(0, 0, u_s) + i_c + cfg.noise_ru_w)
    i_v = a2[0, 2] * (p_c * g(0, 2, steer[0, 0]) + p_s * g(0, 2, u_s))
    sinr_v = p * a2[1, 2] * g(1, 2, steer[1, 2]) / (i_v + cfg.noise_ru_w)
    np.testing.assert_allclose(out.sinr[[0, 2], 1], [sinr_c, sinr_v], rtol=1e-12)
    assert list(zip(out.pair_rsu.tolist(), out.pair_veh.tolist())) == [(0, 0), (0, 1), (1, 2)]
    np.testing.assert_array_equal(out.n_ru, [1, 1, 1])
    lit_t = p_c * g(0, 1, steer[0, 0]) + p_s * g(0, 1, u_s)
    lit_c = p_c * g(0, 0, steer[0, 0]) + p_s * g(0, 0, u_s)
    beta2 = echo_beta2(pg.d_m[0, :2], cfg.wavelength_m, cfg.rcs_m2)
    expect = m * cfg.n_symbols * beta2 * np.array([lit_c, lit_t]) / cfg.noise_tone_w
    np.testing.assert_allclose(out.snr_echo_tot[:2], expect, rtol=1e-12)
    assert out.rate_bps[1] == 0 and np.isnan(out.sinr[1]).all()


def test_zero_share_overlay_on_the_served_vehicle_changes_nothing() -> None:
    sc = road_scenario(2, n_ru=16)
    ov = random_overlay(sc, 8, 30)
    table_server = {}
    for v in range(sc.steer_u.shape[1]):
        for r in sc.allocation.clusters[v]:
            for k in np.flatnonzero(sc.allocation.rho[v]):
                table_server[(int(r), int(k))] = v
    keep = [i for i in range(ov.size) if (int(ov.rsu[i]), int(ov.ru[i])) in table_server]
    target = [table_server[(int(ov.rsu[i]), int(ov.ru[i]))] for i in keep]
    zero = SensingOverlay(ov.rsu[keep], ov.ru[keep], target, np.zeros(len(keep)), ov.steer_u[keep])
    for beams in (angle_mrt(sc.steer_u), csi_mrt(), zero_forcing()):
        a = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(3))
        b = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(3), overlay=zero)
        assert_outcomes_equal(b, a, rtol=1e-14)


def test_overlay_merges_with_the_targets_own_rus() -> None:
    """A target that has its own RUs at r and an overlay on another RU is one pair: RU counts, G and the beam-gain
    sums add (MODEL 12), and B_rms² spans both RUs."""
    cfg, geom, alloc, pg, steer, _ = two_rsu_link()
    rho = alloc.rho.copy()
    rho[1, 3] = True
    alloc = Allocation([[0], [0], [1]], rho)
    overlay = SensingOverlay([0], [1], [1], [0.4], [pg.u[0, 1]])
    beams = angle_mrt(steer)
    both = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0), overlay=overlay)
    own = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0))
    i, j = both.pair_veh.tolist().index(1), own.pair_veh.tolist().index(1)
    assert both.n_ru[i] == 2 and both.G[i] == 2 * own.G[j]
    m, p = cfg.n_antennas, cfg.rsu_power_w / cfg.n_resource_units
    lit = 0.6 * p * dirichlet_gain(pg.u[0, 1] - steer[0, 0], m) + 0.4 * p * m
    beta2 = echo_beta2(pg.d_m[0, 1], cfg.wavelength_m, cfg.rcs_m2)
    added = m * cfg.n_symbols * beta2 * lit / cfg.noise_tone_w
    assert both.snr_echo_tot[i] == pytest.approx(own.snr_echo_tot[j] + added, rel=1e-12)
    assert both.brms2_hz2[i] > own.brms2_hz2[j]


def measured_sinr(y: np.ndarray, symbols: np.ndarray) -> float:
    """|E[y s*]|² / E|y − ĝ s|²: the SINR a receiver measures for the unit-power symbols ``symbols``."""
    g = np.mean(y * np.conj(symbols))
    return float(abs(g) ** 2 / np.mean(np.abs(y - g * symbols) ** 2))


def qpsk(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return (rng.choice([-1.0, 1.0], shape) + 1j * rng.choice([-1.0, 1.0], shape)) / np.sqrt(2)


@pytest.mark.parametrize("coherent", [False, True])
def test_overlay_sinr_equals_symbol_level_simulation(coherent: bool) -> None:
    """Send x_r = √p_c w_c ζ + √p_s w_s s (independent QPSK streams) through the explicit channels: the measured
    SINR of c and of RSU 1's user equals the formula within 2 %, in either combining mode (MODEL 12)."""
    cfg, geom, alloc, pg, steer, overlay = two_rsu_link(0.45)
    out = evaluate_slot(geom, angle_mrt(steer, coherent=coherent), alloc, cfg, np.random.default_rng(0),
                        overlay=overlay)
    m, p, k = cfg.n_antennas, cfg.rsu_power_w / cfg.n_resource_units, 1
    freq = cfg.carrier_hz + ru_offsets_hz(cfg)[k]
    rng = np.random.default_rng(4)
    n_sym = 200_000
    data = qpsk(rng, (3, n_sym))  # ζ_c, s (sensing), ζ_v
    x0 = (np.sqrt(0.55 * p / m) * steering_vector(steer[0, 0], m)[:, None] * data[0]
          + np.sqrt(0.45 * p / m) * steering_vector(overlay.steer_u[0], m)[:, None] * data[1])
    x1 = np.sqrt(p / m) * steering_vector(steer[1, 2], m)[:, None] * data[2]
    for v, own in ((0, 0), (2, 2)):
        h0 = los_channel(freq, pg.d_m[0, v], pg.u[0, v], cfg.wavelength_m, m)
        h1 = los_channel(freq, pg.d_m[1, v], pg.u[1, v], cfg.wavelength_m, m)
        noise = np.sqrt(cfg.noise_ru_w / 2) * (rng.standard_normal(n_sym) + 1j * rng.standard_normal(n_sym))
        y = np.conj(h0) @ x0 + np.conj(h1) @ x1 + noise
        assert measured_sinr(y, data[own]) == pytest.approx(out.sinr[v, k], rel=0.02)


def test_overlay_input_errors() -> None:
    cfg, geom, alloc, pg, steer, _ = two_rsu_link()
    with pytest.raises(ValueError, match="RSU 0 has more than one sensing beam on RU 1"):
        SensingOverlay([0, 0], [1, 1], [1, 0], [0.2, 0.3], [0.5, 0.5])
    with pytest.raises(ValueError, match=r"share\[1\] = 1.5"):
        SensingOverlay([0, 1], [1, 1], [1, 0], [0.2, 1.5], [0.5, 0.5])
    with pytest.raises(ValueError, match=r"steer_u\[0\]"):
        SensingOverlay([0], [1], [1], [0.2], [np.nan])
    with pytest.raises(ValueError, match="expected shape"):
        SensingOverlay([0, 1], [1], [1, 0], [0.2, 0.3], [0.5, 0.5])
    for bad, match in (((0, 1, 3), r"target\[0\] = 3: outside 0..2"), ((2, 1, 1), r"rsu\[0\] = 2"),
                       ((0, 4, 1), r"ru\[0\] = 4")):
        with pytest.raises(ValueError, match=match):
            ov = SensingOverlay([bad[0]], [bad[1]], [bad[2]], [0.2], [0.5])
            evaluate_slot(geom, angle_mrt(steer), alloc, cfg, np.random.default_rng(0), overlay=ov)


def test_overlay_keeps_raw_beams_within_the_power_budget() -> None:
    """Σ_k (1 − share)‖f_rk‖² + share·P_r/K ≤ P_r (MODEL 4, 12): raw beams at full power plus sensing beams on idle
    RUs are rejected; the same sensing beams on the RUs the RSU serves fit."""
    cfg, geom, alloc, pg, steer, _ = two_rsu_link()
    w = np.zeros((2, 4, cfg.n_antennas), complex)
    w[:, 1] = np.sqrt(cfg.rsu_power_w / cfg.n_antennas)
    idle = SensingOverlay([0, 0], [0, 2], [1, 1], [1.0, 1.0], [0.5, 0.5])
    with pytest.raises(ValueError, match="with its sensing beams"):
        evaluate_slot(geom, raw_beams(w), alloc, cfg, np.random.default_rng(0), overlay=idle)
    busy = SensingOverlay([0], [1], [1], [1.0], [0.5])
    out = evaluate_slot(geom, raw_beams(w), alloc, cfg, np.random.default_rng(0), overlay=busy)
    assert out.sinr[0, 1] == 0.0


# --------------------------------------------------------------------------------------------- liu_power_split
def random_links(rng: np.random.Generator, n: int) -> dict:
    return dict(p_total_w=rng.uniform(1e-3, 1.0, n), gamma_min=10 ** rng.uniform(-1, 2, n),
                interference_plus_noise_w=10 ** rng.uniform(-13, -10, n), alpha_c2=10 ** rng.uniform(-11, -8, n),
                g_cc=rng.uniform(1.0, 32.0, n), g_cs=rng.uniform(0.0, 4.0, n))


def sinr_c(link: dict, p_c: np.ndarray, p_s: np.ndarray) -> np.ndarray:
    a2 = link["alpha_c2"]
    return p_c * a2 * link["g_cc"] / (p_s * a2 * link["g_cs"] + link["interference_plus_noise_w"])


def test_liu_split_meets_the_sinr_exactly_when_binding() -> None:
    """p_s* ∈ (0, P): SINR_c(p_c, p_s) = Γ to 1e-12 and p_c + p_s = P; p_s* < 0: comm only (MODEL 12)."""
    link = random_links(np.random.default_rng(0), 4000)
    p_c, p_s = liu_power_split(**link)
    np.testing.assert_allclose(p_c + p_s, link["p_total_w"], rtol=1e-14)
    binding = (p_s > 0) & (p_s < link["p_total_w"])
    infeasible = sinr_c(link, link["p_total_w"], 0.0) < link["gamma_min"]
    assert binding.sum() > 500 and infeasible.sum() > 100
    np.testing.assert_allclose(sinr_c(link, p_c, p_s)[binding], link["gamma_min"][binding], rtol=1e-12)
    assert np.all(p_s[infeasible] == 0.0) and np.all(p_c[infeasible] == link["p_total_w"][infeasible])
    assert not (binding & infeasible).any() and np.all(binding | infeasible | (p_s == link["p_total_w"]))


def test_liu_split_maximises_illumination_among_feasible_splits() -> None:
    """Against a dense grid of p_s ∈ [0, P]: no feasible split (SINR_c ≥ Γ) lights the target more than the closed
    form; with g_tc/g_ts given, the comm beam wins where it points closer at the target (MODEL 12)."""
    rng = np.random.default_rng(1)
    link = random_links(rng, 300)
    g_tc, g_ts = rng.uniform(0.0, 32.0, 300), rng.uniform(0.0, 32.0, 300)
    grid = np.linspace(0.0, 1.0, 20001)[:, None] * link["p_total_w"]
    feasible = sinr_c(link, link["p_total_w"] - grid, grid) >= link["gamma_min"]
    lit_grid = np.where(feasible, (link["p_total_w"] - grid) * g_tc + grid * g_ts, -np.inf).max(axis=0)
    p_c, p_s = liu_power_split(**link, g_tc=g_tc, g_ts=g_ts)
    lit = p_c * g_tc + p_s * g_ts
    ok = feasible.any(axis=0)
    assert ok.sum() > 100
    assert np.all(lit[ok] >= lit_grid[ok] * (1 - 1e-12))
    assert np.all(lit[ok] <= lit_grid[ok] * (1 + 1e-3) + 1e-300)
    assert np.all(p_s[g_ts < g_tc] == 0.0)
    p_c0, p_s0 = liu_power_split(**link)
    np.testing.assert_array_equal(p_s[g_ts >= g_tc], p_s0[g_ts >= g_tc])


def test_liu_split_edge_cases_and_broadcasting() -> None:
    p_c, p_s = liu_power_split(1.0, 0.0, 1e-12, 1e-9, 10.0, 1.0)
    assert (p_c, p_s) == (0.0, 1.0)
    p_c, p_s = liu_power_split(1.0, 10.0, 1e-12, 1e-9, 0.0, 1.0)
    assert (p_c, p_s) == (1.0, 0.0)
    p_c, p_s = liu_power_split(np.ones((3, 1)), np.array([1.0, 2.0]), 1e-12, 1e-9, 10.0, 1.0)
    assert p_c.shape == p_s.shape == (3, 2)


def test_liu_share_from_a_plain_slot_meets_the_target_in_evaluate_slot() -> None:
    """The co-simulation's route: SINR of c without overlay → liu_share → overlay → SINR_c = Γ (MODEL 12)."""
    cfg, geom, alloc, pg, steer, overlay = two_rsu_link()
    beams = angle_mrt(steer)
    alone = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0)).sinr[0, 1]
    m = cfg.n_antennas
    g_cc = dirichlet_gain(pg.u[0, 0] - steer[0, 0], m)
    g_cs = dirichlet_gain(pg.u[0, 0] - overlay.steer_u[0], m)
    gamma = alone / 4.0
    share = float(liu_share(gamma, alone, g_cc, g_cs))
    assert 0.0 < share < 1.0
    ov = SensingOverlay(overlay.rsu, overlay.ru, overlay.target, [share], overlay.steer_u)
    out = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0), overlay=ov)
    assert out.sinr[0, 1] == pytest.approx(gamma, rel=1e-12)
    assert float(liu_share(2.0 * alone, alone, g_cc, g_cs)) == 0.0
