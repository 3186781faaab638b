"""Sensing mutual information, RUs needed per target and the dou_lite schedule (MODEL 12 steps 2–3)."""

from __future__ import annotations

import itertools

import numpy as np
from test_radio_sensing import single_vehicle

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import Allocation
from isac_cosim.radio.beams import csi_mrt
from isac_cosim.radio.mi_schedule import dou_schedule, rus_needed_for_mi, sensing_mi_bits
from isac_cosim.radio.slot import evaluate_slot


def test_mi_formula_and_limits() -> None:
    """I = G log₂(1 + SNR/G): below SNR/ln 2 and tending to it as G grows; G = 1 is the Shannon bound; 0 at G = 0."""
    snr = np.array([0.5, 10.0, 1e4])
    np.testing.assert_allclose(sensing_mi_bits(snr, 1), np.log2(1 + snr), rtol=1e-14)
    big = sensing_mi_bits(snr, 1e12)
    np.testing.assert_allclose(big, snr / np.log(2), rtol=1e-6)
    assert np.all(sensing_mi_bits(snr, 224) < snr / np.log(2))
    assert sensing_mi_bits(5.0, 0) == 0.0


def test_mi_of_a_pair_grows_linearly_with_its_rus() -> None:
    """MODEL 6 scaling in evaluate_slot: with n RUs, SNR_tot = n·SNR₁ and G = n·G₁, so I(n) = n·I(1)."""
    cfg = RadioConfig()
    geom = single_vehicle(cfg)
    mi = []
    for n in (1, 2, 5):
        rho = np.zeros((1, cfg.n_resource_units), bool)
        rho[0, 10:10 + n] = True
        out = evaluate_slot(geom, csi_mrt(), Allocation([[0]], rho), cfg, np.random.default_rng(0))
        mi.append(float(sensing_mi_bits(out.snr_echo_tot[0], out.G[0])))
    np.testing.assert_allclose(mi, [mi[0], 2 * mi[0], 5 * mi[0]], rtol=1e-12)


def test_rus_needed_is_the_smallest_sufficient_count() -> None:
    """Against a brute-force scan n = 0 … max_rus of sensing_mi_bits(n·SNR₁, n·G₁) ≥ I_req, −1 if none (MODEL 12)."""
    rng = np.random.default_rng(0)
    g1, max_rus = 224, 12
    snr1 = np.concatenate([10 ** rng.uniform(-2, 3, 3000), [0.0, 0.0, 5.0]])
    req = np.concatenate([rng.uniform(-10, 2000, 3000), [0.0, 1.0, -1.0]])
    per_ru = sensing_mi_bits(snr1, g1)
    exact = rng.integers(1, max_rus + 1, 300)
    req[:300] = exact * per_ru[:300]
    got = rus_needed_for_mi(snr1, req, max_rus, g1)
    n = np.arange(max_rus + 1)[:, None]
    ok = sensing_mi_bits(n * snr1, n * g1) >= req
    want = np.where(ok.any(axis=0), ok.argmax(axis=0), -1)
    np.testing.assert_array_equal(got, want)
    assert (got == -1).sum() > 100 and (got > 1).sum() > 500 and (got == 0).sum() >= 2
    assert got.dtype == np.int64


def test_dou_schedule_maximises_the_number_of_targets() -> None:
    """For additive costs, no subset of the feasible targets within the budget is larger than the schedule
    (brute force over all subsets), the schedule fits the budget and takes no infeasible target (MODEL 12)."""
    rng = np.random.default_rng(1)
    for _ in range(400):
        t = int(rng.integers(1, 9))
        cost = rng.integers(-1, 7, t)
        budget = int(rng.integers(0, 20))
        sel = dou_schedule(cost, budget)
        assert cost[sel].sum() <= budget and np.all(cost[sel] >= 0)
        best = 0
        feasible = np.flatnonzero(cost >= 0)
        for size in range(feasible.size + 1):
            if any(cost[list(sub)].sum() <= budget for sub in itertools.combinations(feasible, size)):
                best = size
        assert sel.sum() == best


def test_dou_schedule_takes_cheapest_first_and_skips_infinite_costs() -> None:
    sel = dou_schedule(np.array([3.0, np.inf, 1.0, 2.0, 2.0, 0.0]), 5)
    assert sel.tolist() == [False, False, True, True, True, True]
    assert not dou_schedule(np.array([-1, -1]), 10).any()
    assert dou_schedule(np.zeros(0), 3).shape == (0,)
