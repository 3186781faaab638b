"""Random radio scenarios shared by the radio tests (MODEL 2–6); imported by the tests as a helper module."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import Allocation, make_scheduler, serving_clusters
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry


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
