"""The road map as a tracker sees it: the direction of travel of the nearest lane at any point (map data).

Trackers of road vehicles constrain their motion to the road (road-constrained tracking): a vehicle moves along its
lane and drifts across it only slowly. :class:`RoadMap` samples every lane of the network (internal junction lanes
included) every ``step_m`` metres and answers, for n query points at once, the heading of the nearest sample
(a k-d tree, ``scipy.spatial.cKDTree``). Queries inside the map's bounding box read a raster of those answers
(cells of ``step_m`` / 2, built once on the first query, when it has at most ``MAX_RASTER_CELLS`` cells): the
heading of the sample nearest to the cell centre, ~20× cheaper than a tree query for the few hundred points of a
slot and wrong only within a cell's half-diagonal of the border between two lanes' samples. It knows the map,
nothing about the vehicles: what a network operator or a CAV's navigation map holds.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

SAMPLE_STEP_M = 2.0
MAX_RASTER_CELLS = 4_000_000
"""Largest raster built (int32 cells, 16 MB); bigger maps answer every query from the tree."""
RASTER_MARGIN_M = 10.0


class RoadMap:
    """Lane directions by position (module docstring). ``points_xy`` (m, 2) samples, ``heading_rad`` (m,)."""

    def __init__(self, points_xy: np.ndarray, heading_rad: np.ndarray, step_m: float = SAMPLE_STEP_M) -> None:
        self.points_xy = np.asarray(points_xy, float).reshape(-1, 2)
        self.heading_rad = np.asarray(heading_rad, float).reshape(-1)
        self.step_m = float(step_m)
        self._tree = cKDTree(self.points_xy) if self.points_xy.shape[0] else None
        self._raster: np.ndarray | None = None
        self._origin = np.zeros(2)
        self._cell_m = 0.5 * self.step_m

    def _build_raster(self, tree: cKDTree) -> np.ndarray:
        lo = self.points_xy.min(axis=0) - RASTER_MARGIN_M
        hi = self.points_xy.max(axis=0) + RASTER_MARGIN_M
        shape = np.ceil((hi - lo) / self._cell_m).astype(np.int64) + 1
        if int(shape[0]) * int(shape[1]) > MAX_RASTER_CELLS:
            self._raster = np.zeros((0, 0), np.int32)
            return self._raster
        gx = lo[0] + (np.arange(shape[0]) + 0.5) * self._cell_m
        gy = lo[1] + (np.arange(shape[1]) + 0.5) * self._cell_m
        centres = np.stack(np.meshgrid(gx, gy, indexing="ij"), axis=-1).reshape(-1, 2)
        _, idx = tree.query(centres)
        self._raster = idx.astype(np.int32).reshape(shape[0], shape[1])
        self._origin = lo
        return self._raster

    @classmethod
    def from_net(cls, net, step_m: float = SAMPLE_STEP_M) -> RoadMap:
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
            return cls(np.zeros((0, 2)), np.zeros(0), step_m)
        return cls(np.concatenate(points), np.concatenate(headings), step_m)

    @classmethod
    def uniform(cls, heading_rad: float = 0.0) -> RoadMap:
        """Every road runs along ``heading_rad`` (the fake backend's straight lanes)."""
        return cls(np.zeros((1, 2)), np.array([heading_rad]))

    def heading_at(self, xy_m: np.ndarray) -> np.ndarray:
        """(n,) direction of travel of the lane nearest to each point (n, 2); 0 where the map is empty."""
        xy = np.asarray(xy_m, float).reshape(-1, 2)
        tree = self._tree
        if tree is None or xy.shape[0] == 0:
            return np.zeros(xy.shape[0])
        raster = self._raster if self._raster is not None else self._build_raster(tree)
        if raster.size:
            cell_f = np.floor((xy - self._origin) / self._cell_m)  # NaN stays NaN and fails every test below
            if ((cell_f >= 0.0) & (cell_f < raster.shape)).all():  # the usual case: every point inside, finite
                cell = cell_f.astype(np.int64)
                return self.heading_rad[raster[cell[:, 0], cell[:, 1]]]
            xy = np.nan_to_num(xy)  # NaN reads as 0, ±inf as the largest floats
            cell = np.floor((xy - self._origin) / self._cell_m).astype(np.int64)
            inside = (cell >= 0).all(axis=1) & (cell[:, 0] < raster.shape[0]) & (cell[:, 1] < raster.shape[1])
            idx = np.empty(xy.shape[0], np.int64)
            idx[inside] = raster[cell[inside, 0], cell[inside, 1]]
            idx[~inside] = tree.query(xy[~inside])[1]
            return self.heading_rad[idx]
        _, idx = tree.query(np.nan_to_num(xy))
        return self.heading_rad[idx]
