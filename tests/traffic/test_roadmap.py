"""The road map's lane directions (``traffic/roadmap.py``): the raster against the k-d tree it caches, and the
headings against the lanes of a real network."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from isac_cosim.traffic import roadmap
from isac_cosim.traffic.roadmap import RoadMap

NET = Path(__file__).resolve().parents[2] / "sumo_scenarios" / "urban_4lane" / "urban_4lane.net.xml"


@pytest.fixture(scope="module")
def urban():
    import sumolib

    net = sumolib.net.readNet(str(NET), withInternal=True)
    return net, RoadMap.from_net(net)


def _lane_points(net, rng, n, internal=True):
    """n random points on lane centre lines (of internal junction lanes too, if ``internal``), with the lane's
    direction there."""
    lanes = [lane for e in net.getEdges() if internal or e.getFunction() != "internal" for lane in e.getLanes()]
    out, heading = [], []
    for lane in rng.choice(len(lanes), n):
        shape = lanes[lane].getShape()
        k = rng.integers(0, len(shape) - 1)
        (x0, y0), (x1, y1) = shape[k], shape[k + 1]
        t = rng.uniform(0.1, 0.9)
        out.append((x0 + t * (x1 - x0), y0 + t * (y1 - y0)))
        heading.append(math.atan2(y1 - y0, x1 - x0))
    return np.array(out), np.array(heading)


def test_on_the_lanes_between_junctions_the_raster_answers_as_the_tree_with_the_lane_direction(urban):
    net, road = urban
    rng = np.random.default_rng(0)
    xy, heading = _lane_points(net, rng, 3000, internal=False)
    xy += rng.normal(0, 0.5, xy.shape)
    fast = road.heading_at(xy)
    assert road._raster is not None and road._raster.size > 0
    np.testing.assert_array_equal(fast, road.heading_rad[road._tree.query(xy)[1]])
    np.testing.assert_allclose(np.angle(np.exp(1j * (fast - heading))), 0.0, atol=1e-9)


def test_anywhere_the_raster_sample_is_at_most_a_cell_diagonal_farther_than_the_nearest(urban):
    """|p − s_raster| ≤ |p − c| + |c − s_tree| ≤ 2|p − c| + |p − s_tree| ≤ diag + |p − s_tree| (c the cell centre)."""
    net, road = urban
    rng = np.random.default_rng(1)
    xy, _ = _lane_points(net, rng, 3000, internal=True)
    xy += rng.normal(0, 2.0, xy.shape)
    road.heading_at(xy[:1])
    cell = np.floor((xy - road._origin) / road._cell_m).astype(int)
    s_raster = road.points_xy[road._raster[cell[:, 0], cell[:, 1]]]
    d_tree = road._tree.query(xy)[0]
    assert np.all(np.linalg.norm(xy - s_raster, axis=1) <= d_tree + math.sqrt(2) * road._cell_m + 1e-9)
    differ = road.heading_at(xy) != road.heading_rad[road._tree.query(xy)[1]]
    assert 0 < differ.mean() < 0.2, "inside junctions, where internal lanes cross, some answers differ"


def test_points_outside_the_raster_and_maps_too_big_for_one_fall_back_to_the_tree(urban, monkeypatch):
    net, road = urban
    far = np.array([[1e5, 1e5], [-1e5, 3.0]])
    np.testing.assert_array_equal(road.heading_at(far), road.heading_rad[road._tree.query(far)[1]])
    monkeypatch.setattr(roadmap, "MAX_RASTER_CELLS", 10)
    small = RoadMap(road.points_xy, road.heading_rad)
    xy, _ = _lane_points(net, np.random.default_rng(2), 50)
    np.testing.assert_array_equal(small.heading_at(xy), road.heading_rad[road._tree.query(xy)[1]])
    assert small._raster.size == 0


def test_an_empty_map_and_a_uniform_one():
    assert RoadMap(np.zeros((0, 2)), np.zeros(0)).heading_at(np.ones((3, 2))).tolist() == [0, 0, 0]
    np.testing.assert_array_equal(RoadMap.uniform(0.5).heading_at(np.random.default_rng(0).normal(size=(5, 2))),
                                  0.5)


def _plain_heading_at(road, xy):
    """The plain lookup the fast path (every point inside the raster) must equal: NaN as 0, the cell's sample inside
    the raster, the tree outside."""
    xy = np.nan_to_num(np.asarray(xy, float))
    cell = np.floor((xy - road._origin) / road._cell_m).astype(np.int64)
    raster = road._raster
    inside = (cell >= 0).all(axis=1) & (cell[:, 0] < raster.shape[0]) & (cell[:, 1] < raster.shape[1])
    idx = np.empty(xy.shape[0], np.int64)
    idx[inside] = raster[cell[inside, 0], cell[inside, 1]]
    idx[~inside] = road._tree.query(xy[~inside])[1]
    return road.heading_rad[idx]


def test_the_raster_read_equals_the_plain_lookup_inside_outside_and_for_nan(urban):
    net, road = urban
    rng = np.random.default_rng(5)
    xy, _ = _lane_points(net, rng, 500, internal=True)
    xy += rng.normal(0, 3.0, xy.shape)
    np.testing.assert_array_equal(road.heading_at(xy), _plain_heading_at(road, xy))
    lo, hi = road.points_xy.min(axis=0), road.points_xy.max(axis=0)
    mixed = np.concatenate([xy[:50], rng.uniform(lo - 500.0, hi + 500.0, (50, 2)), [[np.nan, 0.0], [0.0, np.nan]]])
    np.testing.assert_array_equal(road.heading_at(mixed), _plain_heading_at(road, mixed))
