"""Each CAV's own sensors (MODEL 7.3): field of view, occlusion, noise and track confirmation, batched over CAVs.

Once per long-term slot, for every CAV:

1. neighbours: every other vehicle within the long range of its viewpoint (its front-bumper centre), found with
   the x-sorted window of ``selection.x_window``;
2. visibility: the visible fraction of each neighbour's rectangle (``occlusion.visible_fractions``); visible iff it
   reaches ``perception.visible_fraction``; with corner radars (MODEL 7.4a: ``perception.range_rear_m``,
   ``range_side_m``) a second sweep from the CAV's centre looking backward, the larger fraction counting;
3. confirmation: a target is reported only once it has been visible in ``perception.confirm_slots`` consecutive
   long-term slots (association by vehicle id, a stated simplification);
4. measurement: the target's centre position and velocity in network coordinates with independent Gaussian
   noise, σ = base + per_m·range per position axis and σ_v per velocity axis (the CAV knows its own pose exactly,
   so a relative measurement is an absolute one).

Rectangles and velocities come from the snapshot (the world the sensors look at); only the noisy, confirmed
measurements leave this module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.config import PerceptionConfig
from isac_cosim.sim.neighbours import x_window
from isac_cosim.sim.perception.occlusion import visible_fractions
from isac_cosim.traffic.snapshot import TrafficSnapshot


@dataclass(frozen=True)
class OnboardMeasurements:
    """The confirmed on-board measurements of one long-term slot, one row per (CAV, target) pair.

    cav:      (m,) int64 position of the observing CAV in the slot's CAV order
    target:   (m,) int64 snapshot row of the measured vehicle
    z:        (m, 4) float64 measured (x, y, ẋ, ẏ) of the target's centre [m, m/s]
    sigma_pos_m, sigma_vel_mps: (m,) float64 noise σ per axis
    range_m:  (m,) float64 range from the viewpoint (nearest point of the rectangle)
    """

    cav: np.ndarray
    target: np.ndarray
    z: np.ndarray
    sigma_pos_m: np.ndarray
    sigma_vel_mps: np.ndarray
    range_m: np.ndarray

    @property
    def covariance(self) -> np.ndarray:
        """(m, 4, 4) diagonal measurement covariance."""
        r = np.zeros((self.cav.size, 4, 4))
        r[:, 0, 0] = r[:, 1, 1] = self.sigma_pos_m**2
        r[:, 2, 2] = r[:, 3, 3] = self.sigma_vel_mps**2
        return r


@dataclass(frozen=True)
class Visibility:
    """Every (CAV, neighbour) pair examined in a slot: cav (E,) position in the CAV order, target (E,) snapshot
    row, fraction (E,) visible fraction, range_m (E,), visible (E,) bool."""

    cav: np.ndarray
    target: np.ndarray
    fraction: np.ndarray
    range_m: np.ndarray
    visible: np.ndarray


class OnboardSensors:
    """On-board perception of every CAV (module docstring); holds the confirmation state across slots."""

    def __init__(self, cfg: PerceptionConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self._streak_keys = np.zeros(0, np.int64)
        self._streak = np.zeros(0, np.int64)

    def visibility(self, snap: TrafficSnapshot, cav_rows: np.ndarray) -> Visibility:
        """FoV and occlusion of every CAV's neighbours within the long range (steps 1–2)."""
        cfg = self.cfg
        heading = snap.heading_rad[cav_rows]
        h = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        view = snap.pos_m[cav_rows, :2] + 0.5 * snap.length_m[cav_rows, None] * h
        reach = (max(cfg.range_long_m, cfg.range_short_m, cfg.range_rear_m + float(snap.length_m.max(initial=0.0)),
                     cfg.range_side_m + float(snap.length_m.max(initial=0.0)))
                 + 0.5 * float(snap.length_m.max(initial=0.0)) + 1e-6)
        xy = snap.pos_m[:, :2]
        cols, inside = x_window(view[:, 0], xy[:, 0], reach)
        d2 = (xy[cols, 0] - view[:, 0, None]) ** 2 + (xy[cols, 1] - view[:, 1, None]) ** 2
        keep = inside & (d2 <= reach * reach) & (cols != cav_rows[:, None])
        counts = keep.sum(axis=1)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        cav_of = np.repeat(np.arange(cav_rows.size), counts)
        targets = cols[keep]
        fraction, rng = visible_fractions(offsets, targets, view, heading, xy, snap.heading_rad, snap.length_m,
                                          snap.width_m, np.radians(cfg.fov_long_half_deg), cfg.range_long_m,
                                          np.radians(cfg.fov_short_half_deg), cfg.range_short_m)
        rear_reach = max(cfg.range_rear_m, cfg.range_side_m)
        if rear_reach > 0 and targets.size:
            fraction, rng = self._corner_radars(snap, cav_rows, cav_of, targets, fraction, rng, rear_reach)
        return Visibility(cav_of, targets, fraction, rng, fraction >= cfg.visible_fraction - 1e-12)

    def _corner_radars(self, snap: TrafficSnapshot, cav_rows: np.ndarray, cav_of: np.ndarray, targets: np.ndarray,
                       fraction: np.ndarray, rng: np.ndarray, reach_m: float) -> tuple[np.ndarray, np.ndarray]:
        """The corner radars of MODEL 7.4a: seen from the CAV's centre looking backward, a rear sector
        ±``fov_rear_half_deg`` to ``range_rear_m`` and all around within ``range_side_m`` (what crosses straight
        ahead of the centre is the forward sensors'), with the same occlusion sweep; a pair's fraction (E,) is the
        larger of the two views', its range that view's."""
        cfg = self.cfg
        centre = snap.pos_m[cav_rows, :2]
        back = snap.heading_rad[cav_rows] + np.pi
        d2 = ((snap.pos_m[targets, :2] - centre[cav_of]) ** 2).sum(axis=1)
        lim = reach_m + 0.5 * float(snap.length_m.max(initial=0.0))
        near = np.flatnonzero(d2 <= lim * lim)
        if near.size == 0:
            return fraction, rng
        counts = np.bincount(cav_of[near], minlength=cav_rows.size)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        f2, r2 = visible_fractions(offsets, targets[near], centre, back, snap.pos_m[:, :2], snap.heading_rad,
                                   snap.length_m, snap.width_m, np.radians(cfg.fov_rear_half_deg), cfg.range_rear_m,
                                   np.pi - 1e-9, cfg.range_side_m)
        better = f2 > fraction[near]
        fraction, rng = fraction.copy(), rng.copy()
        fraction[near[better]] = f2[better]
        rng[near[better]] = r2[better]
        return fraction, rng

    def measure(self, snap: TrafficSnapshot, cav_rows: np.ndarray, vehicle_index: np.ndarray) -> OnboardMeasurements:
        """Confirmed, noisy measurements of this long-term slot (steps 1–4). ``vehicle_index`` (V,) maps snapshot
        rows to stable indices (the confirmation state is kept by vehicle, not by row)."""
        cfg = self.cfg
        vis = self.visibility(snap, cav_rows)
        seen = np.flatnonzero(vis.visible)
        keys = (vehicle_index[cav_rows[vis.cav[seen]]] << 32) | vehicle_index[vis.target[seen]]
        order = np.argsort(keys, kind="stable")
        keys, seen = keys[order], seen[order]
        streak = np.ones(keys.size, np.int64)
        if self._streak_keys.size and keys.size:
            pos = np.minimum(np.searchsorted(self._streak_keys, keys), self._streak_keys.size - 1)
            again = self._streak_keys[pos] == keys
            streak[again] += self._streak[pos[again]]
        self._streak_keys, self._streak = keys, np.minimum(streak, cfg.confirm_slots)
        sel = seen[streak >= cfg.confirm_slots]
        sel.sort()
        cav, target, rng = vis.cav[sel], vis.target[sel], vis.range_m[sel]
        sigma_pos = cfg.sigma_pos_base_m + cfg.sigma_pos_per_m * rng
        sigma_vel = np.full(sel.size, cfg.sigma_speed_mps)
        noise = self.rng.standard_normal((sel.size, 4))
        vel = snap.velocity_mps[target, :2]
        z = np.concatenate([snap.pos_m[target, :2] + sigma_pos[:, None] * noise[:, :2],
                            vel + sigma_vel[:, None] * noise[:, 2:]], axis=1)
        return OnboardMeasurements(cav, target, z, sigma_pos, sigma_vel, rng)
