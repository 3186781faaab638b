"""Random radio scenarios shared by the radio tests (MODEL 2–6); imported by the tests as a helper module."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import Allocation, make_scheduler, serving_clusters
from isac_cosim.radio.beams import angle_mrt
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry
from isac_cosim.radio.noma import NomaPairs, noma_beams, noma_candidates, pair_allocation, pair_demand
from isac_cosim.radio.overlay import SensingOverlay


@dataclass(frozen=True)
class Scenario:
    geometry: SlotGeometry
    allocation: Allocation
    config: RadioConfig
    steer_u: np.ndarray  # (R, V) predicted direction cosines (truth + small error)


def road_scenario(seed: int, n_rsu: int = 3, n_veh: int = 40, n_ru: int = 16, cluster_size: int = 2,
                  pattern: str = "contiguous", max_demand: int = 3, n_antennas: int = 16,
                  road_m: float = 600.0) -> Scenario:
    """RSUs along a straight 4-lane road (axis along it, 3 m set back, 15 m masts), vehicles on random lanes."""
    rng = np.random.default_rng(seed)
    spacing = road_m / n_rsu
    rsu = np.array([[spacing * (i + 0.5), -3.0, 15.0] for i in range(n_rsu)])
    axis = np.tile([1.0, 0.0, 0.0], (n_rsu, 1))
    lanes = np.array([1.75, 5.25, 8.75, 12.25])
    y = lanes[rng.integers(0, 4, n_veh)] + rng.uniform(-0.5, 0.5, n_veh)
    pos = np.stack([rng.uniform(0.0, road_m, n_veh), y, 1.5 + rng.uniform(0.0, 0.3, n_veh)], axis=1)
    vel = np.stack([np.where(y < 7, 1.0, -1.0) * rng.uniform(5, 30, n_veh), rng.normal(0, 0.5, n_veh),
                    np.zeros(n_veh)], axis=1)
    geom = SlotGeometry(rsu, axis, pos, vel, rng.random(n_veh) < 0.5)
    cfg = RadioConfig(n_resource_units=n_ru, n_antennas=n_antennas, cluster_size=cluster_size)
    clusters = serving_clusters(rsu, pos, cluster_size)
    alloc = make_scheduler("round_robin", pattern).schedule(rng.integers(0, max_demand + 1, n_veh), clusters,
                                                            n_rsu, n_ru)
    steer = np.clip(pair_geometry(geom).u + rng.normal(0.0, 2e-3, (n_rsu, n_veh)), -1.0, 1.0)
    return Scenario(geom, alloc, cfg, steer)


def random_overlay(sc: Scenario, seed: int, n_overlays: int, alloc: Allocation | None = None) -> SensingOverlay:
    """Sensing beams on distinct random (RSU, RU) cells, busy or idle: a third aimed at the vehicle the cell
    already serves (merged pairs), the rest at random vehicles; shares in [0.05, 1], plus one share of 0 (on a
    merged pair, so that no target is lit only by a ZF null, whose depth is numerical noise) and one of 1."""
    rng = np.random.default_rng(seed)
    alloc = sc.allocation if alloc is None else alloc
    n_rsu, n_veh = sc.steer_u.shape
    n_ru = sc.config.n_resource_units
    cells = rng.choice(n_rsu * n_ru, size=min(n_overlays, n_rsu * n_ru), replace=False)
    ru, rsu = np.divmod(cells, n_rsu)
    server = np.full((n_ru, n_rsu), -1)
    for v in range(n_veh):
        for r in alloc.clusters[v][alloc.clusters[v] >= 0]:
            server[alloc.rho[v], r] = v
    target = rng.integers(0, n_veh, cells.size)
    own = (rng.random(cells.size) < 1 / 3) & (server[ru, rsu] >= 0)
    target[own] = server[ru, rsu][own]
    share = rng.uniform(0.05, 1.0, cells.size)
    share[:1] = 1.0
    if own.any():
        share[np.flatnonzero(own)[0]] = 0.0
    steer = np.clip(pair_geometry(sc.geometry).u[rsu, target] + rng.normal(0.0, 3e-3, cells.size), -1.0, 1.0)
    return SensingOverlay(rsu, ru, target, share, steer)


@dataclass(frozen=True)
class NomaScenario:
    scenario: Scenario
    allocation: Allocation  # paired: both vehicles of a pair share cluster and RUs
    pairs: NomaPairs
    steer_u: np.ndarray  # (R, V), one beam per pair (noma_beams)


def noma_scenario(seed: int, n_rsu: int = 3, n_veh: int = 60, n_ru: int = 16, cluster_size: int = 2,
                  n_antennas: int = 16, max_demand: int = 3) -> NomaScenario:
    """A road scenario whose vehicles are paired by noma_candidates, scheduled with pair_demand and turned
    into a paired allocation by pair_allocation; random far shares in [½, 1] (both ends included)."""
    sc = road_scenario(seed, n_rsu=n_rsu, n_veh=n_veh, n_ru=n_ru, cluster_size=cluster_size,
                       n_antennas=n_antennas, max_demand=max_demand)
    rng = np.random.default_rng(seed + 1000)
    pg = pair_geometry(sc.geometry)
    clusters = sc.allocation.clusters
    gain = np.take_along_axis(1.0 / pg.d_m.T**2, np.maximum(clusters, 0), axis=1).sum(axis=1)
    near, far = noma_candidates(pg.u, clusters, n_antennas, gain)
    share = rng.uniform(0.5, 1.0, near.size)
    share[:2] = [0.5, 1.0][: near.size]
    pairs = NomaPairs(near, far, share)
    demand = pair_demand(rng.integers(0, max_demand + 1, n_veh), pairs)
    alloc = make_scheduler("round_robin").schedule(demand, clusters, n_rsu, n_ru)
    alloc = pair_allocation(alloc, pairs)
    steer = noma_beams(angle_mrt(sc.steer_u), pairs).steer_u
    return NomaScenario(sc, alloc, pairs, steer)
