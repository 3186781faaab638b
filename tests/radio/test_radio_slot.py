"""evaluate_slot: equality with the plain-loop reference, determinism, input checks (MODEL 2–6, MODEL 10)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from isac_cosim.errors import NumericalError
from isac_cosim.radio.allocation import Allocation, OfdmaError
from isac_cosim.radio.beams import Beams, angle_mrt, csi_mrt, project_power, raw_beams, zero_forcing
from isac_cosim.radio.slot import RadioOutcome, evaluate_slot
from isac_cosim.testing.radio_reference import reference_slot
from radio_scenarios import road_scenario

POSITION_FIELDS = ("xy_hat_m", "est_xy_m")


def assert_outcomes_equal(got: RadioOutcome, want: RadioOutcome, rtol: float = 1e-9) -> None:
    """Same NaN/inf pattern, finite values within rtol (positions: also 1e-9 m absolute)."""
    for f in dataclasses.fields(RadioOutcome):
        a, b = np.asarray(getattr(got, f.name)), np.asarray(getattr(want, f.name))
        assert a.shape == b.shape, f.name
        if a.dtype == bool or np.issubdtype(a.dtype, np.integer):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
            continue
        atol = 1e-9 if f.name in POSITION_FIELDS else 0.0
        np.testing.assert_allclose(a, b, rtol=rtol, atol=atol, equal_nan=True, err_msg=f.name)


def cases():
    rng = np.random.default_rng(99)
    out = []
    for seed, kw in ((1, {}), (2, dict(pattern="comb", n_ru=32)), (3, dict(cluster_size=1, n_rsu=4)),
                     (4, dict(n_veh=25, n_ru=8, max_demand=5)), (5, dict(n_ru=64, n_veh=30, pattern="comb"))):
        sc = road_scenario(seed, **kw)
        n_rsu, n_veh = sc.steer_u.shape
        scale = rng.uniform(0.2, 1.0, (n_rsu, n_veh))
        weights = rng.standard_normal((n_rsu, sc.config.n_resource_units, sc.config.n_antennas)) * (1 + 1j)
        weights = project_power(weights, sc.config.rsu_power_w)
        beams = [angle_mrt(sc.steer_u), angle_mrt(sc.steer_u, scale, coherent=True), csi_mrt(), csi_mrt(scale),
                 zero_forcing(), raw_beams(weights), raw_beams(weights, coherent=False)]
        out += [pytest.param(sc, b, id=f"s{seed}-{b.kind}-{'coh' if b.coherent else 'noncoh'}") for b in beams]
    return out


@pytest.mark.parametrize("sc,beams", cases())
def test_vectorised_equals_plain_loop_reference(sc, beams: Beams) -> None:
    """evaluate_slot == reference_slot to rtol 1e-9 on random scenarios, every beam kind and both combinings."""
    got = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(5))
    want = reference_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(5))
    assert got.pair_rsu.size > 0 and np.isfinite(got.sinr).sum() > 0
    assert_outcomes_equal(got, want)


def test_mixed_cluster_sizes_and_idle_rsus_match_reference() -> None:
    sc = road_scenario(6, n_rsu=4, n_veh=30, n_ru=16)
    clusters = sc.allocation.clusters.copy()
    clusters[::3, 1] = -1
    alloc = Allocation(clusters, sc.allocation.rho & ~np.isin(np.arange(30), [4, 5])[:, None])
    for beams in (angle_mrt(sc.steer_u), csi_mrt(), zero_forcing()):
        got = evaluate_slot(sc.geometry, beams, alloc, sc.config, np.random.default_rng(1))
        want = reference_slot(sc.geometry, beams, alloc, sc.config, np.random.default_rng(1))
        assert_outcomes_equal(got, want)


def test_same_seed_same_outcome() -> None:
    """Determinism: identical generator state → bit-identical outcome; another seed changes only the draws."""
    sc = road_scenario(2, n_veh=50, n_ru=32)
    beams = angle_mrt(sc.steer_u)
    a = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(123))
    b = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(123))
    c = evaluate_slot(sc.geometry, beams, sc.allocation, sc.config, np.random.default_rng(124))
    for f in dataclasses.fields(RadioOutcome):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)
    np.testing.assert_array_equal(a.crb_d_m2, c.crb_d_m2)
    np.testing.assert_array_equal(a.sinr, c.sinr)
    det = a.detected
    assert det.sum() > 3 and np.all(a.d_hat_m[det] != c.d_hat_m[det])


def test_outcome_shapes_and_masks() -> None:
    sc = road_scenario(4, n_veh=25, n_ru=8, max_demand=5)
    out = evaluate_slot(sc.geometry, csi_mrt(), sc.allocation, sc.config, np.random.default_rng(0))
    rho = sc.allocation.rho
    assert out.sinr.shape == rho.shape
    assert np.array_equal(np.isfinite(out.sinr), rho)
    assert np.all(out.rate_bps[~sc.geometry.is_cav] == 0) and np.all(out.rate_bps[~rho.any(axis=1)] == 0)
    served_cav = rho.any(axis=1) & sc.geometry.is_cav
    assert np.all(out.rate_bps[served_cav] > 0)
    pairs = {(r, v) for v in np.flatnonzero(rho.any(axis=1)) for r in sc.allocation.clusters[v] if r >= 0}
    assert set(zip(out.pair_rsu.tolist(), out.pair_veh.tolist())) == pairs
    assert np.all(np.diff(out.pair_rsu * 1000 + out.pair_veh) > 0)
    np.testing.assert_array_equal(out.G, out.n_ru * sc.config.tones_per_ru * sc.config.n_symbols)
    assert np.array_equal(np.isnan(out.u_hat), ~out.detected)


def test_non_finite_inputs_name_the_vehicle_index() -> None:
    sc = road_scenario(1)
    steer = sc.steer_u.copy()
    steer[1, 7] = np.nan
    with pytest.raises(NumericalError, match=r"vehicle index 7: non-finite steer_u"):
        evaluate_slot(sc.geometry, angle_mrt(steer), sc.allocation, sc.config, np.random.default_rng(0))
    scale = np.ones_like(steer)
    scale[0, 3] = np.inf
    with pytest.raises(NumericalError, match=r"vehicle index 3: non-finite power_scale"):
        csi_mrt(scale)


def test_evaluate_slot_rejects_broken_ofdma_and_overpowered_beams() -> None:
    sc = road_scenario(1, n_ru=8)
    rho = sc.allocation.rho.copy()
    v0, v1 = np.flatnonzero(sc.allocation.clusters[:, 0] == 0)[:2]
    rho[[v0, v1], 0] = True
    with pytest.raises(OfdmaError):
        evaluate_slot(sc.geometry, csi_mrt(), Allocation(sc.allocation.clusters, rho), sc.config,
                      np.random.default_rng(0))
    weights = np.ones((3, 8, sc.config.n_antennas), complex)
    with pytest.raises(ValueError, match="radiates"):
        evaluate_slot(sc.geometry, raw_beams(weights), sc.allocation, sc.config, np.random.default_rng(0))


def test_single_tone_pairs_are_detected_without_range() -> None:
    """K = N (Q = 1): a pair on one RU has B_rms = 0, so no range estimate and no position, but u and v_r."""
    sc = road_scenario(7, n_rsu=2, n_veh=20, n_ru=1024, max_demand=1, cluster_size=1, n_antennas=32, road_m=120.0)
    out = evaluate_slot(sc.geometry, csi_mrt(), sc.allocation, sc.config, np.random.default_rng(0))
    single = out.detected & (out.n_ru == 1)
    assert single.any()
    assert np.all(np.isinf(out.crb_d_m2[single])) and np.all(np.isnan(out.d_hat_m[single]))
    assert np.all(np.isfinite(out.u_hat[single])) and np.all(np.isfinite(out.vr_hat_mps[single]))
    assert not out.est_valid[out.pair_veh[single]].any()
