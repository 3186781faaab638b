"""What each CAV knows of the other vehicles (MODEL 7.3): one 2-D track per (CAV, vehicle) pair.

A CAV's knowledge of a vehicle is a constant-acceleration track (``tracking``) fused by the Kalman filter from its
on-board measurements (position and velocity), delivered ISAC reports (the network's track at delivery, with its
covariance) and received V2X broadcasts (a CAV's exact state and acceleration command). Items are fused at the time
they arrive, aged by their latency by the caller (``perception.Perception``). A track without an update for
``perception.track_timeout_s`` is dropped. Association is by vehicle id (a stated simplification).

Pairs are rows of :class:`~isac_cosim.growable.PairIndex` (stable vehicle indices of observer and target); every
operation is an array gather or scatter over pairs.
"""

from __future__ import annotations

import numpy as np

from isac_cosim.growable import Column, GrowableColumns, PairIndex
from isac_cosim.sim.perception import tracking
from isac_cosim.sim.types import SOURCE_ISAC, SOURCE_ONBOARD, SOURCE_V2X, KnownVehicles
from isac_cosim.traffic.roadmap import RoadMap

SOURCE_BITS = (SOURCE_ONBOARD, SOURCE_V2X, SOURCE_ISAC)


KNOWLEDGE_COLUMNS = {"t_state": Column(fill=-np.inf), "x": Column((6,)), "p": Column((6, 6)),
                     "length": Column(fill=np.nan), "width": Column(fill=np.nan), "road": Column(),
                     **{f"t_source{b}": Column(fill=-np.inf) for b in SOURCE_BITS}}
"""Per-pair columns: the track (state time, state, covariance), dimensions and the last update time per source."""


class Knowledge(GrowableColumns):
    """Every CAV's tracks (module docstring)."""

    def __init__(self, jerk_psd: float, timeout_s: float, capacity: int = 4096, road_map: RoadMap | None = None,
                 lateral_psd: float | None = None) -> None:
        super().__init__(KNOWLEDGE_COLUMNS, capacity)
        self.jerk_psd = jerk_psd
        self.lateral_psd = jerk_psd if lateral_psd is None else lateral_psd
        self.timeout_s = timeout_s
        self.pairs = PairIndex()
        self.road_map = road_map

    def psd(self, rows: np.ndarray) -> float | np.ndarray:
        """Jerk density of the tracks in ``rows``: road-aligned with a map (the road direction at the last update,
        from the CAV's navigation map), else isotropic."""
        if self.road_map is None:
            return self.jerk_psd
        return tracking.road_psd(self.road[rows], self.jerk_psd, self.lateral_psd)

    def _last_update(self, rows: np.ndarray) -> np.ndarray:
        last = getattr(self, f"t_source{SOURCE_BITS[0]}")[rows]  # the maximum over the sources, in place
        for b in SOURCE_BITS[1:]:
            np.maximum(last, getattr(self, f"t_source{b}")[rows], out=last)
        return last

    def fuse(self, cav_index: np.ndarray, target_index: np.ndarray, time_s: float, z: np.ndarray, h: np.ndarray,
             r: np.ndarray, source: int, length_m: np.ndarray, width_m: np.ndarray) -> None:
        """Fuse n items of one source at ``time_s`` (already aged to it): CAV ``cav_index[i]`` measured
        z[i] = H x + v, v ~ N(0, r[i]) of vehicle ``target_index[i]``. H (m, 6) is ``H_POSITION_VELOCITY`` (on-board)
        or the identity (a full-state item: ISAC report, V2X broadcast). Pairs are unique within one call."""
        if len(cav_index) == 0:
            return
        rows, used = self.pairs.ensure(PairIndex.key(cav_index, target_index))
        self.ensure(used - 1)
        known = self._last_update(rows) >= time_s - self.timeout_s
        n_known = int(np.count_nonzero(known))
        if n_known:  # predicted and updated in place in the store
            upd = rows if n_known == rows.size else np.where(known, rows, -1)
            dt = time_s - self.t_state[rows]
            if tracking.is_selection(h):
                tracking.predict_update_rows(upd, dt, self.x, self.p, self.psd(rows), z, h, r)
            else:
                k = rows[known]
                self.x[k], self.p[k] = tracking.predict_update(self.x[k], self.p[k], dt[known], self.psd(k),
                                                               z[known], h, r[known])
        if n_known < rows.size:
            new = ~known
            fresh_rows = rows[new]
            if h.shape[0] == 6:
                self.x[fresh_rows], self.p[fresh_rows] = z[new], r[new]
            else:
                self.x[fresh_rows], self.p[fresh_rows] = tracking.initial(z[new, :2], r[new, :2, :2], z[new, 2:4],
                                                                          r[new, 2:4, 2:4], 0.0, INIT_ACCEL_VAR_M2PS4)
            for b in SOURCE_BITS:
                getattr(self, f"t_source{b}")[fresh_rows] = -np.inf
        self.t_state[rows] = time_s
        self.length[rows], self.width[rows] = length_m, width_m
        if self.road_map is not None:
            self.road[rows] = self.road_map.heading_at(self.x[rows, :2])
        getattr(self, f"t_source{source}")[rows] = time_s

    def drop_stale(self, time_s: float) -> int:
        """Drop the tracks without an update for longer than the timeout; returns how many."""
        if self.pairs.keys.size == 0:
            return 0
        stale = self._last_update(self.pairs.rows) < time_s - self.timeout_s
        if stale.any():
            self.reset(self.pairs.drop(stale))
        return int(np.count_nonzero(stale))

    def forget(self, vehicle_index: np.ndarray) -> None:
        """Drop every pair involving these vehicles (they left the network)."""
        self.reset(self.pairs.drop_vehicles(np.asarray(vehicle_index, np.int64)))

    def view(self, cav_index: np.ndarray, time_s: float) -> KnownVehicles:
        """The live tracks of the CAVs ``cav_index`` (n,), predicted to ``time_s`` (module docstring)."""
        keys, rows = self.pairs.keys, self.pairs.rows
        if keys.size == 0 or cav_index.size == 0:
            return KnownVehicles.empty()
        order = np.argsort(cav_index, kind="stable")
        sorted_cav = cav_index[order]
        obs = keys >> 32
        pos = np.minimum(np.searchsorted(sorted_cav, obs), sorted_cav.size - 1)
        mine = sorted_cav[pos] == obs
        r = rows[mine]
        last = self._last_update(r)
        live = last >= time_s - self.timeout_s
        r, sel = r[live], np.flatnonzero(mine)[live]
        cav = order[pos[sel]]
        by_cav = np.argsort(cav, kind="stable")
        r, cav, sel = r[by_cav], cav[by_cav], sel[by_cav]
        x, p = tracking.predict(self.x[r], self.p[r], time_s - self.t_state[r], self.psd(r))
        source = np.zeros(r.size, np.int8)
        for b in SOURCE_BITS:
            source |= np.where(getattr(self, f"t_source{b}")[r] >= time_s - self.timeout_s, b, 0).astype(np.int8)
        return KnownVehicles(cav, keys[sel] & 0xFFFFFFFF, x, p, self.length[r], self.width[r], source,
                             time_s - last[live][by_cav])

    def age(self, cav_index: np.ndarray, target_index: np.ndarray, time_s: float) -> np.ndarray:
        """(n,) time since each pair's last update (inf where the CAV has no live track)."""
        rows = self.pairs.find(PairIndex.key(cav_index, target_index))
        found = rows >= 0
        age = np.full(rows.size, np.inf)
        if found.any():
            a = time_s - self._last_update(rows[found])
            age[found] = np.where(a <= self.timeout_s, a, np.inf)
        return age

    def lookup(self, cav_index: np.ndarray, target_index: np.ndarray, time_s: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(found (n,), x (n, 6), p (n, 6, 6) predicted to ``time_s``, age (n,) since the last update) of given
        pairs; NaN / inf where the CAV has no live track."""
        rows = self.pairs.find(PairIndex.key(cav_index, target_index))
        found = rows >= 0
        x = np.full((rows.size, 6), np.nan)
        p = np.full((rows.size, 6, 6), np.nan)
        age = np.full(rows.size, np.inf)
        if found.any():
            r = rows[found]
            last = self._last_update(r)
            live = last >= time_s - self.timeout_s
            idx = np.flatnonzero(found)[live]
            r = r[live]
            found[:] = False
            found[idx] = True
            x[idx], p[idx] = tracking.predict(self.x[r], self.p[r], time_s - self.t_state[r], self.psd(r))
            age[idx] = time_s - last[live]
        return found, x, p, age


INIT_ACCEL_VAR_M2PS4 = 4.0
"""Prior variance of each acceleration component of a track started by an on-board measurement [m²/s⁴]."""
