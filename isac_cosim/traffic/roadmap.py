"""The road map as a tracker sees it: the direction of travel of the nearest lane at any point (map data).

Trackers of road vehicles constrain their motion to the road (road-constrained tracking): a vehicle moves along its
lane and drifts across it only slowly. :class:`RoadMap` samples every lane of the network (internal junction lanes
included) every ``step_m`` metres and answers, for n query points at once, the heading of the nearest sample
(a k-d tree, ``scipy.spatial.cKDTree``). It knows the map, nothing about the vehicles: what a network operator or a
CAV's navigation map holds.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

SAMPLE_STEP_M = 2.0


class RoadMap:
    """Lane directions by position (module docstring). ``points_xy`` (m, 2) samples, ``heading_rad`` (m,)."""

    def __init__(self, points_xy: np.ndarray, heading_rad: np.ndarray) -> None:
        self.points_xy = np.asarray(points_xy, float).reshape(-1, 2)
        self.heading_rad = np.asarray(heading_rad, float).reshape(-1)
        self._tree = cKDTree(self.points_xy) if self.points_xy.shape[0] else None

    @classmethod
    def from_net(cls, net, step_m: float = SAMPLE_STEP_M) -> "RoadMap":  # noqa: ANN001 - sumolib.net.Net
        """Sample every lane shape of a sumolib network (read with internal lanes for the junctions)."""
        points, headings = [], []
        for edge in net.getEdges(withInternal=True):
            for lane in edge.getLanes():
                shape = lane.getShape()
                for (x0, y0), (x1, y1) in zip(shape[:-1], shape[1:]):
                    length = math.hypot(x1 - x0, y1 - y0)
                    if length <= 0:
                        continue
                    k = max(1, int(math.ceil(length / step_m)))
                    t = (np.arange(k) + 0.5) / k
                    points.append(np.stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)], axis=1))
                    headings.append(np.full(k, math.atan2(y1 - y0, x1 - x0)))
        if not points:
            return cls(np.zeros((0, 2)), np.zeros(0))
        return cls(np.concatenate(points), np.concatenate(headings))

    @classmethod
    def uniform(cls, heading_rad: float = 0.0) -> "RoadMap":
        """Every road runs along ``heading_rad`` (the fake backend's straight lanes)."""
        return cls(np.zeros((1, 2)), np.array([heading_rad]))

    def heading_at(self, xy_m: np.ndarray) -> np.ndarray:
        """(n,) direction of travel of the lane nearest to each point (n, 2); 0 where the map is empty."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        if self._tree is None or xy.shape[0] == 0:
            return np.zeros(xy.shape[0])
        _, idx = self._tree.query(np.nan_to_num(xy))
        return self.heading_rad[idx]
