"""Candidate and neighbour searches (``selection.py``, ``neighbours.py``) against brute force over every pair."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.sim import selection
from isac_cosim.sim.neighbours import nearest, x_window
from isac_cosim.sim.selection import candidate_hdvs


def _brute_ahead(cav_xy, h, cav_len, hdv_xy, hdv_len, k, max_gap, max_lat):
    out_idx, out_gap = [], []
    for i in range(cav_xy.shape[0]):
        found = []
        for j in range(hdv_xy.shape[0]):
            d = hdv_xy[j] - cav_xy[i]
            along = d @ h[i]
            lateral = d[1] * h[i, 0] - d[0] * h[i, 1]
            gap = along - 0.5 * (cav_len[i] + hdv_len[j])
            if -(cav_len[i] + hdv_len[j]) <= gap <= max_gap and abs(lateral) <= max_lat:
                found.append((gap, j))
        found.sort()
        found = found[:k] + [(np.inf, -1)] * (k - min(k, len(found)))
        out_idx.append([j for _, j in found])
        out_gap.append([g for g, _ in found])
    return np.array(out_idx), np.array(out_gap)


@pytest.mark.parametrize("seed, n_cav, n_hdv, k", [(0, 40, 60, 8), (1, 5, 3, 8), (2, 30, 200, 2), (3, 1, 0, 4)])
def test_candidates_ahead_or_alongside_equal_brute_force(seed, n_cav, n_hdv, k):
    rng = np.random.default_rng(seed)
    # a 600 m road along x with lanes 4 m apart, plus a crossing road along y (junction traffic)
    def place(n):
        xy = np.stack([rng.uniform(0, 600, n), rng.integers(0, 4, n) * 4.0], axis=1)
        cross = rng.random(n) < 0.2
        xy[cross] = np.stack([np.full(cross.sum(), 300.0) + rng.integers(0, 2, cross.sum()) * 4.0,
                              rng.uniform(-200, 200, cross.sum())], axis=1)
        ang = np.where(cross, np.pi / 2, np.where(rng.random(n) < 0.5, 0.0, np.pi)) + rng.normal(0, 0.02, n)
        return xy, np.stack([np.cos(ang), np.sin(ang)], axis=1), rng.uniform(4, 14, n)
    cav_xy, h, cav_len = place(n_cav)
    hdv_xy, _, hdv_len = place(n_hdv)
    idx, gap = candidate_hdvs(cav_xy, h, cav_len, hdv_xy, hdv_len, k, 100.0, 6.0)
    ref_idx, ref_gap = _brute_ahead(cav_xy, h, cav_len, hdv_xy, hdv_len, k, 100.0, 6.0)
    np.testing.assert_array_equal(idx, ref_idx)
    np.testing.assert_allclose(gap, ref_gap, rtol=1e-12)
    assert (gap[np.isfinite(gap)] < 0).any() or n_hdv < 10, "vehicles alongside are candidates"


@pytest.mark.parametrize("seed, n, m, k", [(0, 50, 50, 5), (1, 20, 300, 3), (2, 4, 2, 5)])
def test_nearest_equals_brute_force(seed, n, m, k):
    rng = np.random.default_rng(seed)
    a = np.stack([rng.uniform(0, 1000, n), rng.uniform(-10, 10, n)], axis=1)
    b = np.stack([rng.uniform(0, 1000, m), rng.uniform(-10, 10, m)], axis=1)
    idx, dist = nearest(a, b, k, 100.0)
    d = np.linalg.norm(a[:, None] - b[None], axis=2)
    for i in range(n):
        order = [j for j in np.argsort(d[i], kind="stable") if d[i, j] <= 100.0][:k]
        expect = order + [-1] * (k - len(order))
        assert idx[i].tolist() == expect
        np.testing.assert_allclose(dist[i, :len(order)], d[i, order], rtol=1e-12)
        assert np.all(np.isinf(dist[i, len(order):]))


def test_x_window_holds_exactly_the_points_within_the_radius():
    rng = np.random.default_rng(5)
    a, b = rng.uniform(0, 100, 30), rng.uniform(0, 100, 80)
    cols, ok = x_window(a, b, 7.5)
    for i in range(a.size):
        assert sorted(cols[i][ok[i]].tolist()) == sorted(np.flatnonzero(np.abs(b - a[i]) <= 7.5).tolist())


@pytest.mark.parametrize("seed, ties", [(0, False), (1, False), (2, True), (3, True)])
def test_the_candidate_kernel_equals_the_plain_search_to_the_bit(seed, ties):
    """The compiled candidate search (``selection._candidate_kernel``) against its plain NumPy reference
    (``_candidates_plain``: the x-window, the gaps and ``neighbours.smallest``) on every CAV: indices and gaps equal
    to the bit. With ties (HDVs side by side at one x on an axis-aligned road, equal lengths, as SUMO inserts them)
    those CAVs take the plain search, so the order among equal gaps is argpartition's."""
    rng = np.random.default_rng(seed)
    n, m, k = 60, 150, 8
    cav_xy = np.stack([rng.uniform(0, 600, n), rng.integers(0, 4, n) * 3.2], axis=1)
    hdv_xy = np.stack([rng.uniform(0, 600, m), rng.integers(0, 4, m) * 3.2], axis=1)
    hdv_len = rng.uniform(4, 14, m)
    if ties:
        hdv_xy[m // 2:, 0] = hdv_xy[:m - m // 2, 0]
        hdv_len[m // 2:] = hdv_len[:m - m // 2]
        ang = np.where(rng.random(n) < 0.5, 0.0, np.pi)
    else:
        ang = np.where(rng.random(n) < 0.5, 0.0, np.pi) + rng.normal(0, 0.02, n)
    h = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    cav_len = rng.uniform(4, 14, n)
    idx, gap = selection.candidate_hdvs(cav_xy, h, cav_len, hdv_xy, hdv_len, k, 100.0, 6.0)
    reach = float(np.hypot(100.0 + 0.5 * (cav_len.max() + hdv_len.max()), 6.0)) + 1e-6
    order = np.argsort(hdv_xy[:, 0], kind="stable")
    lo = np.searchsorted(hdv_xy[order, 0], cav_xy[:, 0] - reach, side="left")
    hi = np.searchsorted(hdv_xy[order, 0], cav_xy[:, 0] + reach, side="right")
    ref_idx, ref_gap = selection._candidates_plain(cav_xy, h, cav_len, hdv_xy, hdv_len, k, 100.0, 6.0, order, lo,
                                                   hi, np.arange(n))
    np.testing.assert_array_equal(idx, ref_idx)
    np.testing.assert_array_equal(gap, ref_gap)
    tie = np.zeros(n, bool)
    selection._candidate_kernel(cav_xy, h, cav_len, hdv_xy, hdv_len, order, lo, hi, 100.0, 6.0,
                                np.full((n, k), -1, np.int64), np.full((n, k), np.inf), tie)
    assert tie.any() == ties
