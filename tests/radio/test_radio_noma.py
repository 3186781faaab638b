"""NOMA pairs (MODEL 12 dou_lite step 1): reference equality, SIC SINRs at symbol level, OFDMA with pairs,
the far user's power share, candidate pairing and paired allocations."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from test_radio_overlay import measured_sinr, qpsk
from test_radio_slot import assert_outcomes_equal

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import Allocation, OfdmaError, make_scheduler, validate_allocation
from isac_cosim.radio.array import dirichlet_gain, steering_vector
from isac_cosim.radio.beams import Beams, angle_mrt, csi_mrt, project_power, raw_beams, zero_forcing
from isac_cosim.radio.channel import los_channel, ru_offsets_hz
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry
from isac_cosim.radio.noma import (
    NomaPairs,
    noma_beams,
    noma_candidates,
    noma_far_share,
    pair_allocation,
    pair_demand,
    rate_sinr_target,
    sic_sinrs,
)
from isac_cosim.radio.slot import evaluate_slot
from isac_cosim.testing.radio_reference import reference_slot
from radio_scenarios import noma_scenario, random_overlay


def noma_cases():
    out = []
    for seed, kw in ((1, {}), (2, dict(n_ru=32, max_demand=4)), (3, dict(cluster_size=1, n_rsu=4)),
                     (4, dict(n_veh=50, n_ru=16, n_antennas=32, max_demand=4))):
        ns = noma_scenario(seed, **kw)
        sc = ns.scenario
        rng = np.random.default_rng(seed)
        weights = rng.standard_normal((sc.steer_u.shape[0], sc.config.n_resource_units, sc.config.n_antennas))
        weights = 0.5 * project_power(weights * (1 + 1j), sc.config.rsu_power_w)
        scale = noma_beams(angle_mrt(ns.steer_u, rng.uniform(0.3, 1.0, ns.steer_u.shape)), ns.pairs).power_scale
        beams = [angle_mrt(ns.steer_u), angle_mrt(ns.steer_u, scale, coherent=True), csi_mrt(scale),
                 raw_beams(weights)]
        for b in beams:
            for with_overlay in (False, True):
                ov = random_overlay(sc, seed + 7, 20, ns.allocation) if with_overlay else None
                tag = f"s{seed}-{b.kind}-{'coh' if b.coherent else 'noncoh'}{'-overlay' if with_overlay else ''}"
                out.append(pytest.param(ns, b, ov, id=tag))
    return out


@pytest.mark.parametrize("ns,beams,overlay", noma_cases())
def test_noma_vectorised_equals_plain_loop_reference(ns, beams: Beams, overlay) -> None:
    """Paired allocations (with and without sensing overlays): evaluate_slot == reference_slot to rtol 1e-9."""
    sc = ns.scenario
    assert ns.pairs.n_pairs >= 3 and ns.allocation.rho[ns.pairs.near].sum() >= 3
    got = evaluate_slot(sc.geometry, beams, ns.allocation, sc.config, np.random.default_rng(5), overlay=overlay,
                        noma=ns.pairs)
    want = reference_slot(sc.geometry, beams, ns.allocation, sc.config, np.random.default_rng(5), overlay=overlay,
                          noma=ns.pairs)
    assert_outcomes_equal(got, want)


def test_empty_pairs_are_the_plain_slot() -> None:
    ns = noma_scenario(1)
    sc = ns.scenario
    none = NomaPairs(np.zeros(0, int), np.zeros(0, int), np.zeros(0))
    for beams in (angle_mrt(sc.steer_u), csi_mrt()):
        a = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(3))
        b = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(3), noma=none)
        assert_outcomes_equal(b, a, rtol=0.0)


def pair_link(far_share: float = 0.7, coherent: bool = True):
    """RSUs 0 and 1 (cluster of the pair) serve near n (row 0) and far f (row 1) jointly on RU 2; RSU 2 serves
    an interferer i (row 2) on RU 2 as well. K = 4, M = 16, one beam per pair steered at the mean direction."""
    cfg = RadioConfig(n_resource_units=4, n_antennas=16, rsu_power_dbm=10.0)
    geom = SlotGeometry([[0.0, -3.0, 15.0], [150.0, -3.0, 15.0], [300.0, -3.0, 15.0]], np.tile([1.0, 0, 0], (3, 1)),
                        [[70.0, 2.0, 1.5], [82.0, 9.0, 1.5], [230.0, 5.0, 1.5]],
                        [[20.0, 0, 0], [22.0, 0, 0], [-25.0, 0, 0]], [True, True, True])
    rho = np.zeros((3, 4), bool)
    rho[:, 2] = True
    alloc = Allocation([[0, 1], [1, 0], [2, -1]], rho)
    pg = pair_geometry(geom)
    pairs = NomaPairs([0], [1], [far_share])
    beams = noma_beams(angle_mrt(pg.u + 0.002, coherent=coherent), pairs)
    return cfg, geom, alloc, pg, pairs, beams


@pytest.mark.parametrize("coherent", [False, True])
def test_sic_sinrs_equal_the_direct_formula(coherent: bool) -> None:
    """SINR_f = a S_f/((1 − a)S_f + I_f + σ²), SINR_n = (1 − a) S_n/(I_n + σ²) with S the pair beam's received power
    (Σ_r over the cluster, or |Σ_r|² when coherent) and I the interferer's (MODEL 12)."""
    cfg, geom, alloc, pg, pairs, beams = pair_link(0.7, coherent)
    out = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0), noma=pairs)
    m, p, k = cfg.n_antennas, cfg.rsu_power_w / cfg.n_resource_units, 2
    freq = cfg.carrier_hz + ru_offsets_hz(cfg)[k]
    beam = {r: np.sqrt(p / m) * steering_vector(beams.steer_u[r, w], m) for r, w in ((0, 1), (1, 1), (2, 2))}

    def rx(r: int, v: int) -> complex:
        return complex(np.vdot(los_channel(freq, pg.d_m[r, v], pg.u[r, v], cfg.wavelength_m, m), beam[r]))

    def signal(v: int) -> float:
        x = [rx(0, v), rx(1, v)]
        return abs(sum(x)) ** 2 if coherent else sum(abs(z) ** 2 for z in x)

    s_n, s_f = signal(0), signal(1)
    i_n, i_f = abs(rx(2, 0)) ** 2, abs(rx(2, 1)) ** 2
    sinr_f, sinr_n = sic_sinrs(0.7, s_f, i_f + cfg.noise_ru_w, s_n, i_n + cfg.noise_ru_w)
    np.testing.assert_allclose(out.sinr[[1, 0], k], [sinr_f, sinr_n], rtol=1e-12)
    pair_beam_at_i = signal(2)
    np.testing.assert_allclose(out.sinr[2, k], abs(rx(2, 2)) ** 2 / (pair_beam_at_i + cfg.noise_ru_w), rtol=1e-12)
    assert 10 * np.log10(out.sinr[0, k]) > 10 * np.log10(out.sinr[1, k])


def test_sic_sinrs_equal_symbol_level_simulation() -> None:
    """Send f_r(√a s_f + √(1 − a) s_n) from the pair's RSUs and the interferer's stream from RSU 2 through the
    explicit channels: the far user's measured SINR (the near user's symbols as noise) and the near user's after
    cancelling the far symbols (SIC) equal the coherent formulas within 2 % (MODEL 12)."""
    a = 0.75
    cfg, geom, alloc, pg, pairs, beams = pair_link(a, coherent=True)
    out = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0), noma=pairs)
    m, p, k = cfg.n_antennas, cfg.rsu_power_w / cfg.n_resource_units, 2
    freq = cfg.carrier_hz + ru_offsets_hz(cfg)[k]
    rng = np.random.default_rng(9)
    n_sym = 200_000
    s_n, s_f, s_i = qpsk(rng, (3, n_sym))
    superposed = np.sqrt(a) * s_f + np.sqrt(1 - a) * s_n
    x = {r: np.sqrt(p / m) * steering_vector(beams.steer_u[r, 1], m)[:, None] * superposed for r in (0, 1)}
    x[2] = np.sqrt(p / m) * steering_vector(beams.steer_u[2, 2], m)[:, None] * s_i
    for v in (0, 1):
        h = {r: los_channel(freq, pg.d_m[r, v], pg.u[r, v], cfg.wavelength_m, m) for r in range(3)}
        noise = np.sqrt(cfg.noise_ru_w / 2) * (rng.standard_normal(n_sym) + 1j * rng.standard_normal(n_sym))
        y = sum(np.conj(h[r]) @ x[r] for r in range(3)) + noise
        if v == 1:
            assert measured_sinr(y, s_f) == pytest.approx(out.sinr[1, k], rel=0.02)
        else:
            pair_gain = sum(np.vdot(h[r], x[r][:, 0]) / superposed[0] for r in (0, 1))
            y_sic = y - pair_gain * np.sqrt(a) * s_f
            assert measured_sinr(y_sic, s_n) == pytest.approx(out.sinr[0, k], rel=0.02)
            assert measured_sinr(y, s_f) > out.sinr[1, k]


def test_victims_see_the_pair_beams_total_power() -> None:
    """The interferer's SINR does not depend on the far share: it sees the whole pair beam (MODEL 12)."""
    sinr = []
    for a in (0.5, 0.8, 1.0):
        cfg, geom, alloc, pg, pairs, beams = pair_link(a)
        sinr.append(evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0), noma=pairs).sinr[:, 2])
    sinr = np.array(sinr)
    assert np.all(sinr[:, 2] == sinr[0, 2])
    assert sinr[2, 0] == 0.0 and np.all(np.diff(sinr[:, 1]) > 0)


def test_ofdma_rule_with_declared_pairs() -> None:
    """Exactly the declared pairs may share an RSU and RU; they need one cluster and the same RUs (MODEL 12)."""
    cfg, geom, alloc, pg, pairs, beams = pair_link()
    with pytest.raises(OfdmaError, match="RSU 0 would carry vehicles 0 and 1 on RU 2"):
        validate_allocation(alloc, 3)
    validate_allocation(alloc, 3, 4, noma=pairs)
    rho = alloc.rho.copy()
    rho[0, 3] = True
    with pytest.raises(OfdmaError, match=r"NOMA pair 0 \(near 0, far 1\): RU 3 is given to only one of them"):
        validate_allocation(Allocation(alloc.clusters, rho), 3, noma=pairs)
    with pytest.raises(OfdmaError, match="serving clusters"):
        validate_allocation(Allocation([[0, -1], [1, 0], [2, -1]], alloc.rho), 3, noma=pairs)
    third = Allocation([[0, 1], [1, 0], [1, -1]], alloc.rho)
    with pytest.raises(OfdmaError, match="only declared NOMA pairs may share"):
        validate_allocation(third, 3, noma=pairs)
    with pytest.raises(OfdmaError, match="outside 0..2"):
        validate_allocation(alloc, 3, noma=NomaPairs([0], [3], [0.6]))
    with pytest.raises(OfdmaError):
        evaluate_slot(geom, beams, third, cfg, np.random.default_rng(0), noma=pairs)


def test_pair_input_errors() -> None:
    cfg, geom, alloc, pg, pairs, beams = pair_link()
    with pytest.raises(ValueError, match=r"far_share 0.4 outside \[0.5, 1\]"):
        NomaPairs([0], [1], [0.4])
    with pytest.raises(ValueError, match="vehicle 1 appears in more than one place"):
        NomaPairs([0, 1], [1, 2], [0.6, 0.6])
    with pytest.raises(ValueError, match="vehicle 0 appears"):
        NomaPairs([0], [0], [0.6])
    with pytest.raises(ValueError, match="one length"):
        NomaPairs([0, 2], [1], [0.6])
    with pytest.raises(ValueError, match="beams.steer_u differs"):
        evaluate_slot(geom, angle_mrt(pg.u), alloc, cfg, np.random.default_rng(0), noma=pairs)
    scale = np.ones((3, 3))
    scale[0, 0] = 0.5
    with pytest.raises(ValueError, match="beams.power_scale differs"):
        evaluate_slot(geom, csi_mrt(scale), alloc, cfg, np.random.default_rng(0), noma=pairs)
    with pytest.raises(ValueError, match="zero-forcing"):
        evaluate_slot(geom, zero_forcing(), alloc, cfg, np.random.default_rng(0), noma=pairs)


def test_noma_beams_steer_both_users_at_the_mean_direction() -> None:
    cfg, geom, alloc, pg, pairs, beams = pair_link()
    np.testing.assert_array_equal(beams.steer_u[:, 0], beams.steer_u[:, 1])
    np.testing.assert_allclose(beams.steer_u[:, 0], 0.5 * (pg.u[:, 0] + pg.u[:, 1]) + 0.002, rtol=1e-14)
    np.testing.assert_array_equal(beams.steer_u[:, 2], pg.u[:, 2] + 0.002)


# --------------------------------------------------------------------------------------------- far share
def test_far_share_is_the_smallest_that_meets_the_target() -> None:
    """a_f = max(½, a*): SINR_f(a*) = Γ_f to 1e-12 where a* ∈ (½, 1); SINR_f(½) ≥ Γ_f where ½ suffices; infeasible
    iff Γ_f > SINR_f(a_f = 1), then a_f = 1 (MODEL 12)."""
    rng = np.random.default_rng(0)
    alone = 10 ** rng.uniform(-1, 3, 5000)
    gamma = 10 ** rng.uniform(-1, 3, 5000)
    a, feasible = noma_far_share(gamma, alone)
    sinr_f = a * alone / ((1 - a) * alone + 1.0)
    inner = feasible & (a > 0.5)
    assert inner.sum() > 500 and (feasible & (a == 0.5)).sum() > 500 and (~feasible).sum() > 500
    np.testing.assert_allclose(sinr_f[inner], gamma[inner], rtol=1e-12)
    assert np.all(sinr_f[feasible] >= gamma[feasible] * (1 - 1e-12))
    assert np.all(0.5 * alone[feasible & (a == 0.5)] / (0.5 * alone[feasible & (a == 0.5)] + 1)
                  >= gamma[feasible & (a == 0.5)])
    np.testing.assert_array_equal(feasible, gamma <= alone)
    assert np.all(a[~feasible] == 1.0)
    assert noma_far_share(0.0, 5.0)[0] == 0.5


def test_far_share_from_a_first_pass_meets_the_rate_in_evaluate_slot() -> None:
    """The co-simulation's route: evaluate with a_f = 1 → SINR alone → noma_far_share → SINR_f = Γ exactly (the pair
    beam's total power, hence everyone's interference, does not depend on a_f)."""
    cfg, geom, alloc, pg, pairs, beams = pair_link(1.0)
    alone = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0), noma=pairs).sinr[1, 2]
    target_bps = 0.8 * cfg.ru_bandwidth_hz * np.log2(1 + alone)
    gamma = rate_sinr_target(target_bps, 1, cfg.ru_bandwidth_hz)
    a, ok = noma_far_share(gamma, alone)
    assert ok and 0.5 < a < 1
    out = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0), noma=NomaPairs([0], [1], [a]))
    assert out.sinr[1, 2] == pytest.approx(gamma, rel=1e-12)
    assert out.rate_bps[1] == pytest.approx(target_bps, rel=1e-12)


def test_rate_sinr_target() -> None:
    w = 1.92e6
    np.testing.assert_allclose(rate_sinr_target([w, 3 * w, 0.0], [1, 3, 2], w), [1.0, 1.0, 0.0], rtol=1e-15)
    assert rate_sinr_target(1.0, 0, w) == np.inf


# --------------------------------------------------------------------------------------------- candidates
def max_matching(edges: list[tuple[int, int]]) -> int:
    """The size of a maximum matching, by brute force over edge subsets (small graphs only)."""
    best = 0
    for size in range(1, len(edges) + 1):
        found = False
        for subset in itertools.combinations(edges, size):
            used = [v for e in subset for v in e]
            if len(used) == len(set(used)):
                found = True
                break
        if not found:
            break
        best = size
    return best


def test_candidates_are_valid_and_a_maximum_matching_in_one_beam() -> None:
    """Pairs are disjoint, inside one beam (|Δu| < 1/M) and one cluster, near = larger gain; with the test on one
    RSU their number is that of a maximum matching of the in-beam graph (brute force, MODEL 12)."""
    rng = np.random.default_rng(3)
    m = 8
    for _ in range(200):
        n = int(rng.integers(2, 9))
        u = rng.uniform(-0.5, 0.5, n)
        clusters = rng.integers(0, 2, (n, 1))
        gain = rng.random(n)
        eligible = rng.random(n) < 0.9
        near, far = noma_candidates(u, clusters, m, gain, eligible)
        both = np.concatenate([near, far])
        assert both.size == np.unique(both).size and np.all(eligible[both])
        assert np.all(np.abs(u[near] - u[far]) < 1 / m) and np.all(clusters[near, 0] == clusters[far, 0])
        assert np.all(gain[near] >= gain[far])
        edges = [(i, j) for i in range(n) for j in range(i + 1, n) if eligible[i] and eligible[j]
                 and clusters[i, 0] == clusters[j, 0] and abs(u[i] - u[j]) < 1 / m]
        assert near.size == max_matching(edges)


def test_candidates_on_a_road_hold_at_every_rsu_of_the_cluster() -> None:
    ns = noma_scenario(5, n_veh=80)
    pg = pair_geometry(ns.scenario.geometry)
    clusters = ns.scenario.allocation.clusters
    near, far = ns.pairs.near, ns.pairs.far
    assert near.size > 10
    for n, f in zip(near, far):
        assert set(clusters[n]) == set(clusters[f])
        for r in clusters[n][clusters[n] >= 0]:
            assert abs(pg.u[r, n] - pg.u[r, f]) < 1 / ns.scenario.config.n_antennas
        gain = lambda v: np.sum(1 / pg.d_m[clusters[v], v] ** 2)  # noqa: E731
        assert gain(n) >= gain(f)
    none = noma_candidates(pg.u, np.full((80, 2), -1), 16, np.ones(80))
    assert none[0].size == 0


# --------------------------------------------------------------------------------------------- allocations
def test_pair_demand_and_allocation_give_each_pair_the_far_users_rus() -> None:
    """Scheduling pair_demand then pair_allocation: each pair shares the RUs granted to its far user, nobody else
    changes, and the result obeys the OFDMA rule with the pairs declared."""
    ns = noma_scenario(6, n_veh=70, n_ru=32)
    sc = ns.scenario
    rng = np.random.default_rng(6 + 1000)
    rng.uniform(0.5, 1.0, ns.pairs.n_pairs)
    demand = pair_demand(rng.integers(0, 4, 70), ns.pairs)
    assert np.all(demand[ns.pairs.near] == 0)
    clusters = sc.allocation.clusters
    plain = make_scheduler("round_robin").schedule(demand, clusters, 3, 32)
    paired = pair_allocation(plain, ns.pairs)
    validate_allocation(paired, 3, 32, noma=ns.pairs)
    np.testing.assert_array_equal(paired.rho[ns.pairs.near], plain.rho[ns.pairs.far])
    np.testing.assert_array_equal(paired.rho[ns.pairs.far], plain.rho[ns.pairs.far])
    others = np.setdiff1d(np.arange(70), ns.pairs.near)
    np.testing.assert_array_equal(paired.rho[others], plain.rho[others])
    assert paired.rho[ns.pairs.near].sum() > 0


def test_pair_allocation_merges_disjoint_rus_and_rejects_split_clusters() -> None:
    cfg, geom, alloc, pg, pairs, beams = pair_link()
    rho = np.zeros((3, 4), bool)
    rho[0, 0] = rho[1, 3] = rho[2, 1] = True
    merged = pair_allocation(Allocation(alloc.clusters, rho), pairs)
    assert merged.rho[0].tolist() == merged.rho[1].tolist() == [True, False, False, True]
    np.testing.assert_array_equal(merged.clusters[0], merged.clusters[1])
    validate_allocation(merged, 3, 4, noma=pairs)
    with pytest.raises(OfdmaError, match="serving clusters"):
        pair_allocation(Allocation([[0, -1], [1, 0], [2, -1]], rho), pairs)


def test_near_user_gain_from_pairing_on_a_shared_ru() -> None:
    """Sanity of the benchmark: on one RU the pair delivers a higher sum rate than the far user alone (the near
    user, with its larger gain, rides at 1 − a_f without hurting the far user beyond its target)."""
    cfg, geom, alloc, pg, pairs, beams = pair_link(1.0)
    alone = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0), noma=pairs)
    a, _ = noma_far_share(alone.sinr[1, 2] / 3.0, alone.sinr[1, 2])
    out = evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0), noma=NomaPairs([0], [1], [a]))
    assert out.rate_bps[0] + out.rate_bps[1] > alone.rate_bps[1]
    assert dirichlet_gain(pg.u[0, 0] - beams.steer_u[0, 0], 16) > 0.8 * 16
