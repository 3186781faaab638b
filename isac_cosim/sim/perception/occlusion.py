"""Field of view and occlusion of the on-board sensors (MODEL 7.3), one compiled sweep per CAV.

Every vehicle is its rectangle (length × width about its centre and heading). Seen from a CAV's front-bumper centre
(the viewpoint) a target spans an interval [θ_lo, θ_hi] of bearings relative to the CAV's heading and lies at range r
(the distance from the viewpoint to the nearest point of its rectangle). The field of view is a long-range sector
|θ| ≤ θ_long up to r_long and a short-range sector |θ| ≤ θ_short up to r_short: at range r the target can be seen in
the bearings {|θ| ≤ θ_long if r ≤ r_long} ∪ {|θ| ≤ θ_short if r ≤ r_short}. The visible fraction of a target is the
measure of its interval that lies in the field of view at its range and is not covered by the interval of any
nearer vehicle, divided by the measure of its whole interval. It is visible iff that fraction reaches the
threshold (``perception.visible_fraction``).

:func:`visible_fractions` sorts each CAV's neighbours by range and sweeps them nearest first, keeping the union of
the bearings covered so far as sorted disjoint intervals (numba; O(k log k + k·u) per CAV for k neighbours and u
covering intervals, no Python loop per pair). Rectangles behind the viewpoint (bearing interval crossing ±π) are
never in the field of view and do not occlude what is. A rectangle whose bounding disk lies wholly beside the field
of view at its range (``_disk_misses_wedge``) is skipped before its four arctangents: it is neither seen nor hides
anything seen. ``tests/sim/test_occlusion.py`` holds the plain reference (dense bearing sampling) it is checked
against.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True)
def _rect_view(px: float, py: float, ch: float, sh: float, tx: float, ty: float, tc: float, ts: float,
               half_len: float, half_wid: float) -> tuple[float, float, float, bool]:
    """(θ_lo, θ_hi, range, ok) of a rectangle (centre t, heading (tc, ts), half sizes) seen from p with heading
    (ch, sh); ok is False when the interval crosses ±π (behind) or the viewpoint is inside the rectangle."""
    lo = math.inf
    hi = -math.inf
    for a in (-1.0, 1.0):
        for b in (-1.0, 1.0):
            cx = tx + a * half_len * tc - b * half_wid * ts - px
            cy = ty + a * half_len * ts + b * half_wid * tc - py
            theta = math.atan2(ch * cy - sh * cx, ch * cx + sh * cy)
            lo = min(lo, theta)
            hi = max(hi, theta)
    rng = _rect_range(px, py, tx, ty, tc, ts, half_len, half_wid)
    ok = rng > 0.0 and hi - lo < math.pi
    return lo, hi, rng, ok


@numba.njit(cache=True)
def _rect_range(px: float, py: float, tx: float, ty: float, tc: float, ts: float, half_len: float,
                half_wid: float) -> float:
    """Distance from p to the nearest point of the rectangle (0 inside)."""
    dx, dy = px - tx, py - ty
    local_x = dx * tc + dy * ts
    local_y = -dx * ts + dy * tc
    ex = max(abs(local_x) - half_len, 0.0)
    ey = max(abs(local_y) - half_wid, 0.0)
    return math.hypot(ex, ey)


@numba.njit(cache=True)
def _covered(lo: float, hi: float, starts: np.ndarray, ends: np.ndarray, count: int, fov: float) -> float:
    """Measure of [lo, hi] ∩ [−fov, fov] that the first ``count`` sorted disjoint intervals cover."""
    a = max(lo, -fov)
    b = min(hi, fov)
    if b <= a:
        return 0.0
    total = 0.0
    for k in range(count):
        s = max(starts[k], a)
        e = min(ends[k], b)
        if e > s:
            total += e - s
    return total


@numba.njit(cache=True)
def _insert(lo: float, hi: float, starts: np.ndarray, ends: np.ndarray, count: int, out_s: np.ndarray,
            out_e: np.ndarray) -> int:
    """Add [lo, hi] to the sorted disjoint union held in starts/ends[:count]; returns the new count (out_s, out_e:
    scratch of at least count + 1)."""
    n = 0
    placed = False
    for k in range(count):
        if ends[k] < lo:
            out_s[n] = starts[k]
            out_e[n] = ends[k]
            n += 1
        elif starts[k] > hi:
            if not placed:
                out_s[n] = lo
                out_e[n] = hi
                n += 1
                placed = True
            out_s[n] = starts[k]
            out_e[n] = ends[k]
            n += 1
        else:
            lo = min(lo, starts[k])
            hi = max(hi, ends[k])
    if not placed:
        out_s[n] = lo
        out_e[n] = hi
        n += 1
    starts[:n] = out_s[:n]
    ends[:n] = out_e[:n]
    return n


@numba.njit(cache=True)
def _fov_at(rng: float, fov_long: float, range_long: float, fov_short: float, range_short: float) -> float:
    """Half-angle of the field of view at range ``rng`` (−1 beyond both sectors)."""
    if rng <= range_short:
        return max(fov_short, fov_long) if rng <= range_long else fov_short
    if rng <= range_long:
        return fov_long
    return -1.0


@numba.njit(cache=True, inline="always")
def _disk_misses_wedge(fx: float, fy: float, radius: float, cos_half: float, sin_half: float) -> bool:
    """Whether the disk of ``radius`` about (fx, fy) (viewer frame: x along the heading) misses, by more than a
    rounding margin, both the wedge |θ| ≤ φ (φ < π/2, given by cos φ, sin φ) and the ray straight behind the
    viewpoint (the ±π cut of the bearings). A rectangle inside such a disk has all its corner bearings on one side of
    the wedge, so it is neither seen nor hides anything seen (the cheap test before the four arctangents of
    :func:`_rect_view`)."""
    reach = radius + 1e-6 * (1.0 + abs(fx) + abs(fy) + radius)
    q = abs(fy)
    if fx >= 0.0:
        if fx * fx + q * q <= reach * reach:
            return False
    elif q <= reach:
        return False
    across = q * cos_half - fx * sin_half  # > 0: outside the wedge, beyond its boundary ray on the side of fy
    if across <= 0.0:
        return False
    if fx * cos_half + q * sin_half >= 0.0:
        return across > reach
    return fx * fx + q * q > reach * reach


@numba.njit(cache=True)
def _sweep(offsets: np.ndarray, neighbours: np.ndarray, view_xy: np.ndarray, view_heading: np.ndarray,
           xy: np.ndarray, heading: np.ndarray, half_len: np.ndarray, half_wid: np.ndarray, fov_long: float,
           range_long: float, fov_short: float, range_short: float, out_fraction: np.ndarray,
           out_range: np.ndarray) -> None:
    most = 0
    for i in range(offsets.size - 1):
        most = max(most, offsets[i + 1] - offsets[i])
    lo = np.empty(most)  # scratch for one viewer, reused by all
    hi = np.empty(most)
    rng = np.empty(most)
    ok = np.empty(most, np.bool_)
    relevant = np.empty(most, np.int64)
    behind_unseen = max(fov_long, fov_short) <= 0.5 * math.pi
    starts = np.empty(most + 1)
    ends = np.empty(most + 1)
    out_s = np.empty(most + 1)
    out_e = np.empty(most + 1)
    cos_h = np.empty(heading.size)  # each vehicle's heading once, not once per viewer
    sin_h = np.empty(heading.size)
    radius = np.empty(heading.size)  # of the disk about each rectangle
    for j in range(heading.size):
        cos_h[j] = math.cos(heading[j])
        sin_h[j] = math.sin(heading[j])
        radius[j] = math.hypot(half_len[j], half_wid[j])
    trig_of, cos_fov, sin_fov = math.nan, 1.0, 0.0  # cos, sin of the last half-angle met
    for i in range(offsets.size - 1):
        a, b = offsets[i], offsets[i + 1]
        k = b - a
        if k == 0:
            continue
        ch, sh = math.cos(view_heading[i]), math.sin(view_heading[i])
        n_rel = 0
        for m in range(k):
            j = neighbours[a + m]
            out_fraction[a + m] = 0.0
            if behind_unseen:
                dx = xy[j, 0] - view_xy[i, 0]
                dy = xy[j, 1] - view_xy[i, 1]
                fx = ch * dx + sh * dy
                if fx < -(half_len[j] + half_wid[j]):  # wholly behind the viewpoint's lateral line: no bearings
                    out_range[a + m] = _rect_range(view_xy[i, 0], view_xy[i, 1], xy[j, 0], xy[j, 1], cos_h[j],
                                                   sin_h[j], half_len[j], half_wid[j])  # within ±90°
                    continue
                r_m = _rect_range(view_xy[i, 0], view_xy[i, 1], xy[j, 0], xy[j, 1], cos_h[j], sin_h[j], half_len[j],
                                  half_wid[j])
                fov = _fov_at(r_m, fov_long, range_long, fov_short, range_short)
                if fov != trig_of:
                    trig_of, cos_fov, sin_fov = fov, math.cos(fov), math.sin(fov)
                if fov <= 0.0 or _disk_misses_wedge(fx, ch * dy - sh * dx, radius[j], cos_fov, sin_fov):
                    out_range[a + m] = r_m  # beyond the sectors, or wholly beside the field of view at its range
                    continue
            lo[m], hi[m], rng[m], ok[m] = _rect_view(view_xy[i, 0], view_xy[i, 1], ch, sh, xy[j, 0], xy[j, 1],
                                                     cos_h[j], sin_h[j], half_len[j], half_wid[j])
            out_range[a + m] = rng[m]
            # only a rectangle whose bearings meet the field of view at its range can be seen or hide anything
            # seen (the field of view narrows with range; whatever it hides is farther)
            fov = _fov_at(rng[m], fov_long, range_long, fov_short, range_short)
            if ok[m] and fov > 0.0 and hi[m] > -fov and lo[m] < fov:
                relevant[n_rel] = m
                n_rel += 1
        order = relevant[:n_rel][np.argsort(rng[relevant[:n_rel]])]
        count = 0
        for m in order:
            width = hi[m] - lo[m]
            fov = _fov_at(rng[m], fov_long, range_long, fov_short, range_short)
            if width > 0.0:
                in_fov = max(min(hi[m], fov) - max(lo[m], -fov), 0.0)
                visible = in_fov - _covered(lo[m], hi[m], starts, ends, count, fov)
                out_fraction[a + m] = max(visible, 0.0) / width
            else:
                out_fraction[a + m] = 0.0
            count = _insert(lo[m], hi[m], starts, ends, count, out_s, out_e)


def visible_fractions(offsets: np.ndarray, neighbours: np.ndarray, view_xy_m: np.ndarray, view_heading_rad: np.ndarray,
                      xy_m: np.ndarray, heading_rad: np.ndarray, length_m: np.ndarray, width_m: np.ndarray,
                      fov_long_rad: float, range_long_m: float, fov_short_rad: float, range_short_m: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Visible fraction and range of every (viewer, neighbour) pair (module docstring).

    offsets: (n + 1,) int64 CSR offsets, viewer i's neighbours are ``neighbours[offsets[i]:offsets[i + 1]]`` (rows of
    the vehicle arrays; a viewer must not list itself); view_xy_m (n, 2), view_heading_rad (n,): viewpoints (front
    bumper centres) and headings; xy_m (V, 2), heading_rad, length_m, width_m (V,): every vehicle's rectangle.
    Half-angles ``fov_*_rad`` of the two sectors and their ranges. Returns (fraction (E,), range_m (E,)) aligned with
    ``neighbours``.
    """
    e = int(neighbours.size)
    fraction = np.zeros(e)
    rng = np.full(e, np.inf)
    if e:
        _sweep(np.ascontiguousarray(offsets, np.int64), np.ascontiguousarray(neighbours, np.int64),
               np.ascontiguousarray(view_xy_m, np.float64), np.ascontiguousarray(view_heading_rad, np.float64),
               np.ascontiguousarray(xy_m, np.float64), np.ascontiguousarray(heading_rad, np.float64),
               0.5 * np.ascontiguousarray(length_m, np.float64), 0.5 * np.ascontiguousarray(width_m, np.float64),
               float(fov_long_rad), float(range_long_m), float(fov_short_rad), float(range_short_m), fraction, rng)
    return fraction, rng
