"""The network's tracks (MODEL 6, 7.3): what the RSUs know of every vehicle they sensed.

One 2-D constant-acceleration track (``tracking``) per vehicle, indexed by the run's stable vehicle index. A short-term
slot's detections update it with

* the radio layer's fused horizontal position fix and its MODEL 2 covariance (``RadioOutcome.est_xy_m``,
  ``est_cov_xy_m2``), and
* with Doppler, each detecting RSU's radial speed v̂_r = −ℓᵀv + noise (variance CRB + floor²), ℓ the unit line of
  sight from the RSU to the track's position estimate (at the vehicle antenna height): a scalar measurement of the
  velocity, which the filter turns into speed and heading over a few slots.

No ground truth enters: lines of sight use the fix, not the vehicle. A track not updated for ``reset_s`` starts
anew from its next fix. Tracks are what ISAC reports carry (the track predicted to the delivery time, with its
covariance) and what the RSUs steer their beams at.
"""

from __future__ import annotations

import numpy as np

from isac_cosim.growable import Column, GrowableColumns
from isac_cosim.radio.slot import RadioOutcome
from isac_cosim.sim import tracking
from isac_cosim.traffic.roadmap import RoadMap

INIT_SPEED_VAR_M2PS2 = 100.0
"""Prior variance of each velocity component of a new track without a speed measurement [m²/s²]."""
INIT_ACCEL_VAR_M2PS4 = 4.0
"""Prior variance of each acceleration component of a new track [m²/s⁴]."""

NETWORK_COLUMNS = {"t": Column(fill=-np.inf), "x": Column((6,)), "p": Column((6, 6)),
                   "length": Column(fill=np.nan), "width": Column(fill=np.nan), "road": Column()}


class NetworkTracks(GrowableColumns):
    """Per-vehicle network tracks (module docstring); time −inf: never sensed.

    With a ``road_map`` the motion is road-constrained (``tracking.road_psd``): the road direction at each fix, from
    the map, orients the process noise (``jerk_psd`` along, ``lateral_psd`` across) and a new track's velocity prior
    (``INIT_SPEED_VAR_M2PS2`` along, ``lateral_speed_var`` across). Without one both are isotropic."""

    def __init__(self, jerk_psd: float, reset_s: float, antenna_height_m: float = 1.5, capacity: int = 1024,
                 road_map: RoadMap | None = None, lateral_psd: float | None = None,
                 lateral_speed_var: float = INIT_SPEED_VAR_M2PS2) -> None:
        super().__init__(NETWORK_COLUMNS, capacity)
        self.jerk_psd = jerk_psd
        self.lateral_psd = jerk_psd if lateral_psd is None else lateral_psd
        self.lateral_speed_var = lateral_speed_var
        self.reset_s = reset_s
        self.antenna_height_m = antenna_height_m
        self.road_map = road_map

    def psd(self, index: np.ndarray) -> float | np.ndarray:
        """Jerk density of the tracks ``index``: road-aligned with a map, else the isotropic ``jerk_psd``."""
        if self.road_map is None:
            return self.jerk_psd
        return tracking.road_psd(self.road[index], self.jerk_psd, self.lateral_psd)

    def ingest(self, time_s: float, outcome: RadioOutcome, index: np.ndarray, length_m: np.ndarray,
               width_m: np.ndarray, rsu_pos_m: np.ndarray, doppler: bool = True) -> np.ndarray:
        """Fuse one short-term slot's detections of the slot's V_a vehicles (``outcome`` is over them; ``index``,
        ``length_m``, ``width_m`` (V_a,) are theirs: dimensions are measured with the target, a stated
        simplification). Returns the positions (into the V_a vehicles) whose fix was valid."""
        valid = np.flatnonzero(outcome.est_valid)
        if valid.size == 0:
            return valid
        idx = index[valid]
        self.ensure(idx)
        z, r = outcome.est_xy_m[valid], outcome.est_cov_xy_m2[valid]
        if self.road_map is not None:
            self.road[idx] = self.road_map.heading_at(z)
        fresh = time_s - self.t[idx] <= self.reset_s
        x = np.empty((idx.size, 6))
        p = np.empty((idx.size, 6, 6))
        if fresh.any():
            old = idx[fresh]
            xp, pp = tracking.predict(self.x[old], self.p[old], time_s - self.t[old], self.psd(old))
            x[fresh], p[fresh] = tracking.update(xp, pp, z[fresh], tracking.H_POSITION, r[fresh])
        if not fresh.all():
            new = idx[~fresh]
            prior = (INIT_SPEED_VAR_M2PS2 if self.road_map is None else
                     tracking.road_psd(self.road[new], INIT_SPEED_VAR_M2PS2, self.lateral_speed_var))
            x[~fresh], p[~fresh] = tracking.initial(z[~fresh], r[~fresh], None, None, prior, INIT_ACCEL_VAR_M2PS4)
        if doppler:
            x, p = self._radial_speeds(outcome, valid, x, p, rsu_pos_m)
        self.x[idx], self.p[idx], self.t[idx] = x, p, time_s
        self.length[idx], self.width[idx] = length_m[valid], width_m[valid]
        return valid

    def _radial_speeds(self, outcome: RadioOutcome, valid: np.ndarray, x: np.ndarray, p: np.ndarray,
                       rsu_pos_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sequential scalar updates with each detecting RSU's radial speed (the k-th detection of every vehicle in
        round k, so that each round is one batched update)."""
        det = np.flatnonzero(outcome.detected & np.isfinite(outcome.vr_hat_mps))
        slot_of = np.full(outcome.est_valid.size, -1, np.int64)
        slot_of[valid] = np.arange(valid.size)
        det = det[slot_of[outcome.pair_veh[det]] >= 0]
        if det.size == 0:
            return x, p
        veh = slot_of[outcome.pair_veh[det]]
        order = np.argsort(veh, kind="stable")
        det, veh = det[order], veh[order]
        first = np.searchsorted(veh, veh, side="left")
        rank = np.arange(veh.size) - first
        for k in range(int(rank.max()) + 1):
            sel = rank == k
            v, d = veh[sel], det[sel]
            los = np.concatenate([x[v, :2], np.full((v.size, 1), self.antenna_height_m)], axis=1)
            los -= rsu_pos_m[outcome.pair_rsu[d]]
            los /= np.linalg.norm(los, axis=1, keepdims=True)
            h = np.zeros((v.size, 6))
            h[:, 2], h[:, 3] = -los[:, 0], -los[:, 1]
            x[v], p[v] = tracking.update_scalar(x[v], p[v], outcome.vr_hat_mps[d], h, outcome.var_vr_m2ps2[d])
        return x, p

    def predict(self, index: np.ndarray, time_s: float, max_age_s: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(fresh (n,) bool: updated within ``max_age_s``; states (n, 6) and covariances (n, 6, 6) predicted to
        ``time_s``, NaN where not fresh)."""
        index = np.asarray(index, np.int64)
        self.ensure(index)
        age = time_s - self.t[index]
        fresh = age <= max_age_s
        x = np.full((index.size, 6), np.nan)
        p = np.full((index.size, 6, 6), np.nan)
        if fresh.any():
            f = index[fresh]
            x[fresh], p[fresh] = tracking.predict(self.x[f], self.p[f], age[fresh], self.psd(f))
        return fresh, x, p

    def predict_position(self, index: np.ndarray, time_s: float, max_age_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(fresh (n,), xy (n, 2) predicted to ``time_s``, NaN where not fresh) without covariances (beam steering)."""
        index = np.asarray(index, np.int64)
        self.ensure(index)
        age = time_s - self.t[index]
        fresh = age <= max_age_s
        xy = np.full((index.size, 2), np.nan)
        if fresh.any():
            xy[fresh] = tracking.predict_state(self.x[index[fresh]], age[fresh])[:, :2]
        return fresh, xy

    def updated_at(self, index: np.ndarray) -> np.ndarray:
        """(n,) time of each vehicle's last fix (−inf: never)."""
        self.ensure(index)
        return self.t[np.asarray(index, np.int64)]

    def forget(self, index: np.ndarray) -> None:
        """Drop the tracks of vehicles that left the network."""
        index = np.asarray(index, np.int64)
        self.ensure(index)
        self.reset(index)
