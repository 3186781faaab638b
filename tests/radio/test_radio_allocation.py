"""Serving clusters, the OFDMA rule, schedulers and RU patterns (MODEL 5, 6)."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.errors import UserError
from isac_cosim.radio.allocation import (
    Allocation,
    OfdmaError,
    make_scheduler,
    serving_clusters,
    stream_table,
    validate_allocation,
    water_fill,
)
from isac_cosim.radio.sensing import tone_bandwidth_rms2_hz2
from radio_scenarios import road_scenario


def test_serving_clusters_are_the_nearest_rsus_nearest_first() -> None:
    rng = np.random.default_rng(0)
    rsu = rng.uniform(0, 500, (5, 3))
    veh = rng.uniform(0, 500, (50, 3))
    clusters = serving_clusters(rsu, veh, 2)
    d = np.linalg.norm(veh[:, None, :] - rsu[None, :, :], axis=2)
    np.testing.assert_array_equal(clusters, np.argsort(d, axis=1)[:, :2])
    assert serving_clusters(rsu[:1], veh, 2).shape == (50, 1)


def load(alloc: Allocation, n_rsu: int) -> np.ndarray:
    """Streams per (RSU, RU), counted the plain way."""
    out = np.zeros((n_rsu, alloc.rho.shape[1]), int)
    for v, row in enumerate(alloc.clusters):
        for r in row[row >= 0]:
            out[r] += alloc.rho[v]
    return out


@pytest.mark.parametrize("name", ["round_robin", "request_weighted"])
@pytest.mark.parametrize("pattern", ["contiguous", "comb"])
@pytest.mark.parametrize("cluster_size", [1, 2])
def test_schedulers_obey_the_ofdma_rule(name: str, pattern: str, cluster_size: int) -> None:
    """Every RSU carries ≤ 1 stream per RU, nobody gets more RUs than asked, and a saturated RSU is busy."""
    rng = np.random.default_rng(7)
    n_rsu, n_veh, n_ru = 4, 120, 32
    rsu = np.array([[125.0 + 250 * i, -3.0, 15.0] for i in range(n_rsu)])
    pos = np.stack([rng.uniform(0, 1000, n_veh), rng.uniform(0, 14, n_veh), np.full(n_veh, 1.5)], axis=1)
    clusters = serving_clusters(rsu, pos, cluster_size)
    sched = make_scheduler(name, pattern)
    for _ in range(5):
        demand = rng.integers(0, 5, n_veh)
        alloc = sched.schedule(demand, clusters, n_rsu, n_ru, weight=rng.random(n_veh))
        validate_allocation(alloc, n_rsu, n_ru)
        assert load(alloc, n_rsu).max() <= 1
        got = alloc.rho.sum(axis=1)
        assert np.all(got <= demand)
        assert np.all(got[demand == 0] == 0)
        assert load(alloc, n_rsu).sum(axis=1).min() >= n_ru // 2


def test_single_cell_uses_every_ru_and_round_robin_is_fair() -> None:
    """One RSU, K = 4, 10 vehicles wanting 1 RU: each slot serves 4, and every vehicle is served twice in 5 slots."""
    sched = make_scheduler("round_robin")
    clusters = np.zeros((10, 1), np.int64)
    counts = np.zeros(10, int)
    for _ in range(5):
        alloc = sched.schedule(np.ones(10, int), clusters, 1, 4)
        assert alloc.rho.sum() == 4
        counts += alloc.rho.any(axis=1)
    assert counts.tolist() == [2] * 10


def test_round_robin_rotation_survives_churn() -> None:
    """Keyed by stable ids, the rotation stays exactly fair while the rows are reordered every slot, and a
    vehicle that joins late queues behind those already waiting."""
    sched = make_scheduler("round_robin")
    rng = np.random.default_rng(1)
    keys = np.arange(100, 112)
    served = {int(k): 0 for k in keys}
    for _ in range(32):
        order = rng.permutation(keys.size)
        alloc = sched.schedule(np.ones(keys.size, int), np.zeros((keys.size, 1), np.int64), 1, 3,
                               veh_keys=keys[order])
        for k in keys[order][alloc.rho.any(axis=1)]:
            served[int(k)] += 1
    assert set(served.values()) == {32 * 3 // 12}
    late = sched.schedule(np.ones(13, int), np.zeros((13, 1), np.int64), 1, 12, veh_keys=np.arange(100, 113))
    assert not late.rho[12].any() and late.rho[:12].any(axis=1).all()


def test_request_weighted_serves_heavier_requests_first() -> None:
    sched = make_scheduler("request_weighted")
    weight = np.array([0.1, 5.0, 0.2, 3.0, 4.0, 0.3])
    alloc = sched.schedule(np.ones(6, int), np.zeros((6, 1), np.int64), 1, 3, weight=weight)
    assert np.flatnonzero(alloc.rho.any(axis=1)).tolist() == [1, 3, 4]


def test_groups_share_a_common_rsu_max_min_fairly() -> None:
    """Cluster groups on a chain of RSUs ({0,1}, {1,2}, {2,3}) share each RSU max–min fairly in the fraction of
    demand served (a small group gets all it asks, the rest is split), weights scale the shares, and groups
    with disjoint RSU sets reuse the same RUs."""
    assert water_fill([40, 40, 40], [40.0, 40.0, 40.0], [[0, 1], [1, 2], [2, 3]], 4, 32) == [16, 16, 16]
    assert water_fill([5, 40, 40], [5.0, 40.0, 40.0], [[0, 1], [1, 2], [2, 3]], 4, 32) == [5, 16, 16]
    assert water_fill([10, 40], [1.0, 3.0], [[0], [0]], 1, 32) == [8, 24]
    clusters = np.array([[0, 1]] * 5 + [[2, 3]] * 5)
    alloc = make_scheduler("round_robin").schedule(np.full(10, 8), clusters, 4, 16)
    assert alloc.rho[:5].sum() == 16 and alloc.rho[5:].sum() == 16
    validate_allocation(alloc, 4, 16)


def test_comb_pattern_spreads_rus_over_the_band() -> None:
    """A lone vehicle asking for 16 of 1024 RUs: contiguous gives 16 adjacent RUs, comb 16 RUs 64 apart, whose
    RMS bandwidth is 64× larger (the MODEL 6 sensing knob)."""
    clusters = np.zeros((1, 1), np.int64)
    contiguous = np.flatnonzero(make_scheduler("round_robin", "contiguous").schedule([16], clusters, 1, 1024).rho[0])
    comb = np.flatnonzero(make_scheduler("round_robin", "comb").schedule([16], clusters, 1, 1024).rho[0])
    assert np.all(np.diff(contiguous) == 1)
    assert np.all(np.diff(comb) == 64)
    ratio = tone_bandwidth_rms2_hz2(comb.astype(float)) / tone_bandwidth_rms2_hz2(contiguous.astype(float))
    assert ratio == pytest.approx(64.0**2)


def test_validator_rejects_broken_ofdma() -> None:
    clusters = np.array([[0, 1], [1, -1], [2, -1]])
    rho = np.zeros((3, 4), bool)
    rho[0, 2] = rho[1, 2] = True
    with pytest.raises(OfdmaError, match="RSU 1 would carry vehicles 0 and 1 on RU 2"):
        validate_allocation(Allocation(clusters, rho), 3)
    assert isinstance(OfdmaError("x"), UserError)
    rho[1, 2], rho[2, 2] = False, True
    validate_allocation(Allocation(clusters, rho), 3)
    with pytest.raises(OfdmaError, match="outside 0..2"):
        validate_allocation(Allocation([[0, 3], [1, -1], [2, -1]], rho), 3)
    with pytest.raises(OfdmaError, match="repeats an RSU"):
        validate_allocation(Allocation([[1, 1], [1, -1], [2, -1]], rho), 3)
    with pytest.raises(OfdmaError, match="vehicle 2 has RUs but an empty serving cluster"):
        validate_allocation(Allocation([[0, 1], [1, -1], [-1, -1]], rho), 3)
    with pytest.raises(OfdmaError, match="expected K = 8"):
        validate_allocation(Allocation(clusters, rho), 3, 8)


def test_stream_table_lists_every_stream_once() -> None:
    sc = road_scenario(3, n_rsu=3, n_veh=30, n_ru=8)
    table = stream_table(sc.allocation, 3)
    expect = {(int(r), int(k), v) for v in range(30) for k in np.flatnonzero(sc.allocation.rho[v])
              for r in sc.allocation.clusters[v] if r >= 0}
    got = {(int(r), int(table.ru[e]), int(table.veh[e])) for e, r in zip(table.stream_entry, table.stream_rsu)}
    assert got == expect
    for k, r in zip(*np.nonzero(table.server >= 0)):
        assert (int(r), int(k), int(table.server[k, r])) in expect


def test_unknown_scheduler_is_a_user_error() -> None:
    with pytest.raises(UserError, match="radio.scheduler: unknown scheduler 'fifo'"):
        make_scheduler("fifo")
    with pytest.raises(UserError, match="radio.ru_pattern"):
        make_scheduler("round_robin", "zigzag")
