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

import numba
import numpy as np

from isac_cosim.growable import Column, GrowableColumns
from isac_cosim.radio.slot import RadioOutcome
from isac_cosim.sim.perception import tracking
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
        age = time_s - self.t[idx]
        fresh = age <= self.reset_s
        n_fresh = int(np.count_nonzero(fresh))
        if n_fresh:  # predicted and updated in place in the store (the vehicles are unique)
            tracking.predict_update_rows(idx if n_fresh == idx.size else np.where(fresh, idx, -1), age, self.x,
                                         self.p, self.psd(idx), z, tracking.H_POSITION, r)
        if n_fresh < idx.size:
            new = idx[~fresh]
            prior = (INIT_SPEED_VAR_M2PS2 if self.road_map is None else
                     tracking.road_psd(self.road[new], INIT_SPEED_VAR_M2PS2, self.lateral_speed_var))
            self.x[new], self.p[new] = tracking.initial(z[~fresh], r[~fresh], None, None, prior, INIT_ACCEL_VAR_M2PS4)
        if doppler:
            det, veh = self._detections(outcome, valid)
            if det.size:
                _radial_speed_updates(self.x, self.p, idx[veh], rsu_pos_m[outcome.pair_rsu[det]],
                                      self.antenna_height_m, outcome.vr_hat_mps[det], outcome.var_vr_m2ps2[det])
        self.t[idx] = time_s
        self.length[idx], self.width[idx] = length_m[valid], width_m[valid]
        return valid

    @staticmethod
    def _detections(outcome: RadioOutcome, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(det, veh): the detections with a radial speed of the vehicles with a valid fix, in the outcome's order,
        and each one's position in ``valid``."""
        det = np.flatnonzero(outcome.detected & np.isfinite(outcome.vr_hat_mps))
        slot_of = np.full(outcome.est_valid.size, -1, np.int64)
        slot_of[valid] = np.arange(valid.size)
        det = det[slot_of[outcome.pair_veh[det]] >= 0]
        return det, slot_of[outcome.pair_veh[det]]

    def predict(self, index: np.ndarray, time_s: float, max_age_s: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(fresh (n,) bool: updated within ``max_age_s``; states (n, 6) and covariances (n, 6, 6) predicted to
        ``time_s``, NaN where not fresh)."""
        fresh, xf, pf = self.predict_fresh(index, time_s, max_age_s)
        if xf.shape[0] == fresh.size:
            return fresh, xf, pf
        x = np.full((fresh.size, 6), np.nan)
        p = np.full((fresh.size, 6, 6), np.nan)
        x[fresh], p[fresh] = xf, pf
        return fresh, x, p

    def predict_fresh(self, index: np.ndarray, time_s: float, max_age_s: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`predict` of the fresh tracks only: (fresh (n,) bool, states (f, 6), covariances (f, 6, 6) of the f
        fresh ones, in order)."""
        index = np.asarray(index, np.int64)
        self.ensure(index)
        age = time_s - self.t[index]
        fresh = age <= max_age_s
        if fresh.all():
            return fresh, *tracking.predict(self.x[index], self.p[index], age, self.psd(index))
        f = index[fresh]
        return fresh, *tracking.predict(self.x[f], self.p[f], age[fresh], self.psd(f))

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


@numba.njit(cache=True)
def _radial_speed_updates(x: np.ndarray, p: np.ndarray, track: np.ndarray, rsu_pos_m: np.ndarray, height_m: float,
                          vr_mps: np.ndarray, var_m2ps2: np.ndarray) -> None:
    """In place, in order: for each detection d, the scalar Kalman update of track ``track[d]`` (x (n, 6), p (n, 6,
    6)) with v̂_r = h·x + noise, h = (0, 0, −ℓ_x, −ℓ_y, 0, 0), ℓ the unit line of sight from ``rsu_pos_m[d]`` (3,) to
    the track's current position at ``height_m``. A compiled kernel; the plain reference (``tracking.update_scalar``
    per detection) is in ``tests/sim/test_tracking.py``."""
    ph = np.empty(6)
    for d in range(track.size):
        k = track[d]
        lx = x[k, 0] - rsu_pos_m[d, 0]
        ly = x[k, 1] - rsu_pos_m[d, 1]
        lz = height_m - rsu_pos_m[d, 2]
        norm = np.sqrt(lx * lx + ly * ly + lz * lz)
        hx, hy = -lx / norm, -ly / norm
        for i in range(6):
            ph[i] = p[k, i, 2] * hx + p[k, i, 3] * hy
        s = hx * ph[2] + hy * ph[3] + var_m2ps2[d]
        innov = vr_mps[d] - (hx * x[k, 2] + hy * x[k, 3])
        for i in range(6):
            x[k, i] += ph[i] / s * innov
        for i in range(6):
            for j in range(i, 6):
                v = 0.5 * ((p[k, i, j] - ph[i] * ph[j] / s) + (p[k, j, i] - ph[j] * ph[i] / s))
                p[k, i, j] = v
                p[k, j, i] = v
