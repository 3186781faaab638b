"""Neighbour searches over vehicle positions, batched: an x-sorted window instead of dense n × m distance matrices.

:func:`x_window` gives, for each query point, the points within an x-range (a sweep over the points sorted by x),
so the searches cost O(n·w) for windows of w points; :func:`nearest` and the candidate searches of ``selection``
build on it.
"""

from __future__ import annotations

import numpy as np


def x_window(a_x: np.ndarray, b_x: np.ndarray, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """For each point of ``a_x`` (n,), the points of ``b_x`` (m,) with |x_b − x_a| ≤ ``radius_m``: a sweep over b
    sorted by x, so the neighbour searches below cost O(n·w) for a window of w points instead of O(n·m).

    Returns (cols (n, w) int64 indices into b, in increasing x; ok (n, w) bool, False for padding).
    """
    order = np.argsort(b_x, kind="stable")
    xs = b_x[order]
    lo = np.searchsorted(xs, a_x - radius_m, side="left")
    hi = np.searchsorted(xs, a_x + radius_m, side="right")
    w = int((hi - lo).max()) if a_x.size else 0
    pos = lo[:, None] + np.arange(w)
    ok = pos < hi[:, None]
    cols = order[np.minimum(pos, max(xs.size - 1, 0))] if xs.size else np.zeros(pos.shape, np.int64)
    return cols, ok


def smallest(key: np.ndarray, cols: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ≤ k smallest finite ``key`` (n, w) per row, smallest first: (cols (n, k) −1-padded, key (n, k)
    inf-padded)."""
    n, w = key.shape
    kk = min(k, w)
    if kk == 0:
        return np.full((n, k), -1, np.int64), np.full((n, k), np.inf)
    part = np.argpartition(key, kk - 1, axis=1)[:, :kk] if kk < w else np.broadcast_to(np.arange(w), (n, w))
    kp = np.take_along_axis(key, part, axis=1)
    order = np.argsort(kp, axis=1, kind="stable")
    part = np.take_along_axis(part, order, axis=1)
    kp = np.take_along_axis(kp, order, axis=1)
    fin = np.isfinite(kp)
    idx = np.where(fin, np.take_along_axis(cols, part, axis=1), -1)
    dist = np.where(fin, kp, np.inf)
    if kk < k:
        idx = np.concatenate([idx, np.full((n, k - kk), -1, np.int64)], axis=1)
        dist = np.concatenate([dist, np.full((n, k - kk), np.inf)], axis=1)
    return idx, dist


def nearest(a_xy: np.ndarray, b_xy: np.ndarray, k: int, max_m: float) -> tuple[np.ndarray, np.ndarray]:
    """For each row of ``a_xy`` (n, 2), the ≤ k nearest rows of ``b_xy`` (m, 2) within ``max_m``, nearest first.

    Returns (idx (n, k) int64 with −1 padding, distance (n, k) with inf padding).
    """
    n, m = a_xy.shape[0], b_xy.shape[0]
    if n == 0 or m == 0:
        return np.full((n, k), -1, np.int64), np.full((n, k), np.inf)
    cols, inside = x_window(a_xy[:, 0], b_xy[:, 0], max_m)
    d2 = (a_xy[:, 0, None] - b_xy[cols, 0]) ** 2 + (a_xy[:, 1, None] - b_xy[cols, 1]) ** 2
    key = np.where(inside & (np.sqrt(d2) <= max_m), d2, np.inf)
    idx, d2k = smallest(key, cols, k)
    return idx, np.sqrt(d2k)


def lookup(values: np.ndarray, idx: np.ndarray, fill: int = -1) -> np.ndarray:
    """values[idx] where idx ≥ 0, else ``fill`` (safe for an empty ``values``)."""
    out = np.full(idx.shape, fill, dtype=values.dtype)
    ok = idx >= 0
    out[ok] = values[idx[ok]]
    return out
