"""What each CAV knows about other vehicles (ARCHITECTURE perception.py; MODEL 6, 7, 12).

Three sources feed a CAV's knowledge:

* its **on-board sensor**: range-limited (``perception.onboard_range_m``), leader only, Gaussian noise on gap and
  speed (σ = 0.5 m, 0.1 m/s), sampled once per long-term slot;
* **V2X broadcasts** of other CAVs (position, speed, acceleration u, steering α), relayed by the RSUs and received
  only in a slot whose delivery test passes (MODEL 5);
* **ISAC reports** of HDVs: the network's track of the HDV (horizontal position with the CRB-consistent covariance
  of MODEL 2/6; speed and acceleration from a Kalman filter on the along-road positions and radial speeds),
  delivered on request; each report keeps its age and source.

Knowledge is one fused best estimate per (CAV, vehicle) pair, stored in flat arrays (rows handed out by a
dictionary keyed by SUMO ids). Estimates are predicted forward at constant velocity (constant acceleration for
broadcasts) with a random-acceleration process noise, and fused with the on-board measurement by inverse
variance. Data association is by SUMO id: a report says which vehicle it describes (the RSU tracks it), and the
CAV's predecessor is the one SUMO names; the *values* a CAV uses are only what it measured or received.

The network side (:class:`NetworkTracks`) keeps the RSUs' latest fused track of every sensed vehicle; it is what an
ISAC report carries and what the RSUs steer their beams at.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.config import PerceptionConfig
from isac_cosim.growable import Column, GrowableColumns
from isac_cosim.radio.geometry import travel_cosine
from isac_cosim.radio.sensing import speed_along
from isac_cosim.radio.slot import RadioOutcome
from isac_cosim.sim.types import SOURCE_ISAC, SOURCE_ONBOARD, SOURCE_V2X, LeaderView
from isac_cosim.traffic.snapshot import TrafficSnapshot

PROCESS_ACCEL_STD_MPS2 = 1.0
"""Random-acceleration process noise used to age an estimate [m/s²]."""


def _inflate(var_pos: np.ndarray, var_speed: np.ndarray, age_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = PROCESS_ACCEL_STD_MPS2
    return var_pos + (0.5 * q * age_s**2) ** 2, var_speed + (q * age_s) ** 2


class PairIndex:
    """Rows of (observer, target) pairs of stable vehicle indices, found with vectorised binary search.

    A pair is the int64 key ``observer << 32 | target``; ``keys`` is kept sorted so that :meth:`find` is one
    ``searchsorted`` for any number of pairs. Rows of dropped pairs are recycled.
    """

    def __init__(self) -> None:
        self.keys = np.empty(0, np.int64)
        self.rows = np.empty(0, np.int64)
        self.free: list[int] = []
        self.size = 0

    @staticmethod
    def key(observer: np.ndarray, target: np.ndarray) -> np.ndarray:
        return (np.asarray(observer, np.int64) << 32) | np.asarray(target, np.int64)

    def find(self, keys: np.ndarray) -> np.ndarray:
        """Row of each key (−1 where absent)."""
        if self.keys.size == 0:
            return np.full(keys.shape, -1, np.int64)
        pos = np.minimum(np.searchsorted(self.keys, keys), self.keys.size - 1)
        return np.where(self.keys[pos] == keys, self.rows[pos], -1)

    def ensure(self, keys: np.ndarray) -> tuple[np.ndarray, int]:
        """Rows of the keys, creating missing ones; returns (rows, number of rows in use)."""
        rows = self.find(keys)
        missing = np.unique(keys[rows < 0])
        if missing.size:
            n_reuse = min(len(self.free), missing.size)
            new = np.array(self.free[len(self.free) - n_reuse:][::-1] + list(range(self.size, self.size + missing.size
                                                                                     - n_reuse)), np.int64)
            del self.free[len(self.free) - n_reuse:]
            self.size += missing.size - n_reuse
            keys_all = np.concatenate([self.keys, missing])
            rows_all = np.concatenate([self.rows, new])
            order = np.argsort(keys_all, kind="stable")
            self.keys, self.rows = keys_all[order], rows_all[order]
            rows = self.find(keys)
        return rows, self.size

    def drop_vehicles(self, index: np.ndarray) -> np.ndarray:
        """Remove every pair whose observer or target is in ``index``; returns their rows."""
        if self.keys.size == 0 or index.size == 0:
            return np.empty(0, np.int64)
        gone = np.isin(self.keys >> 32, index) | np.isin(self.keys & 0xFFFFFFFF, index)
        rows = self.rows[gone]
        self.free.extend(rows.tolist())
        self.keys, self.rows = self.keys[~gone], self.rows[~gone]
        return rows


@dataclass(frozen=True)
class Estimates:
    """A batch of estimates of n vehicles at time t: xy (n, 2), cov (n, 2, 2), speed, accel and variances (n,)."""

    xy_m: np.ndarray
    cov_xy_m2: np.ndarray
    speed_mps: np.ndarray
    speed_var_m2ps2: np.ndarray
    accel_mps2: np.ndarray
    time_s: np.ndarray
    source: int
    accel_var_m2ps4: np.ndarray | None = None
    """Variance of ``accel_mps2`` (None: exact where given, e.g. a V2X broadcast)."""

    def take(self, sel: np.ndarray) -> "Estimates":
        """The estimates at positions ``sel``."""
        return Estimates(self.xy_m[sel], self.cov_xy_m2[sel], self.speed_mps[sel], self.speed_var_m2ps2[sel],
                         self.accel_mps2[sel], self.time_s[sel], self.source,
                         None if self.accel_var_m2ps4 is None else self.accel_var_m2ps4[sel])


class NetworkTracks(GrowableColumns):
    """The RSUs' track of each sensed vehicle: what ISAC reports carry and what beams steer at.

    Horizontal position: the latest fused ISAC estimate (MODEL 6 fusion, with its covariance). Motion along the
    vehicle's heading: a constant-acceleration Kalman filter on (s, ϑ, z) — s the along-heading coordinate, white
    jerk of spectral density :data:`TRACK_JERK_PSD` — updated with the along-heading position and, where the
    RSUs measured radial speeds, the speed (MODEL 6 estimates with CRB + floor variances). The filter is what
    gives a CAV its HDV leader's acceleration, which no on-board sensor of MODEL 12 measures. A track whose
    heading turned by more than :data:`TRACK_RESET_RAD` or that was not updated for :data:`TRACK_RESET_S` restarts.

    Indexed by the run's stable vehicle index (``registry.VehicleRegistry``), so that lookups in the short-term
    loop are array gathers. Time is −inf for a vehicle never sensed.
    """

    def __init__(self, capacity: int = 1024) -> None:
        super().__init__(TRACK_COLUMNS, capacity)

    def update(self, index: np.ndarray, t_s: float, xy_m: np.ndarray, cov_m2: np.ndarray, heading_rad: np.ndarray,
               speed_mps: np.ndarray, speed_var: np.ndarray) -> None:
        """Fuse this slot's estimates of the vehicles ``index`` (n,): positions (n, 2) with covariances (n, 2, 2),
        headings (n,) (the lane direction), and radial-speed-based speeds with variances (n,) (inf: none)."""
        if index.size == 0:
            return
        self.ensure(index)
        c, sn = np.cos(heading_rad), np.sin(heading_rad)
        s_meas = xy_m[:, 0] * c + xy_m[:, 1] * sn
        s_var = c * c * cov_m2[:, 0, 0] + 2 * c * sn * cov_m2[:, 0, 1] + sn * sn * cov_m2[:, 1, 1]
        dt = t_s - self.t[index]
        h_old = self.heading[index]
        turn = np.abs(np.remainder(heading_rad - h_old + np.pi, 2 * np.pi) - np.pi)
        fresh = (dt <= TRACK_RESET_S) & (turn <= TRACK_RESET_RAD)
        a = np.where(fresh, dt, 0.0)
        # a carried-over track: its along-heading coordinate re-expressed in the current heading, then predicted
        old_xy = self.xy[index]
        x0 = self.x0[index] + old_xy[:, 0] * (c - np.cos(h_old)) + old_xy[:, 1] * (sn - np.sin(h_old))
        x1, x2 = self.x1[index], self.x2[index]
        p00, p01, p02 = self.p00[index], self.p01[index], self.p02[index]
        p11, p12, p22 = self.p11[index], self.p12[index], self.p22[index]
        b = 0.5 * a * a
        q = TRACK_JERK_PSD
        x0, x1 = x0 + a * x1 + b * x2, x1 + a * x2
        a3 = a * b
        p00, p01, p02, p11, p12, p22 = (
            p00 + 2 * a * p01 + 2 * b * p02 + a * a * p11 + 2 * a3 * p12 + b * b * p22 + q * a3 * b / 5,
            p01 + a * p02 + a * p11 + 3 * b * p12 + a3 * p22 + q * b * b / 2,
            p02 + a * p12 + b * p22 + q * a3 / 3,
            p11 + 2 * a * p12 + a * a * p22 + q * 2 * a3 / 3,
            p12 + a * p22 + q * b,
            p22 + q * a)
        has_v = np.isfinite(speed_var)
        new = ~fresh
        if new.any():
            x0 = np.where(new, s_meas, x0)
            x1 = np.where(new, np.where(has_v, speed_mps, 0.0), x1)
            x2 = np.where(new, 0.0, x2)
            p00 = np.where(new, s_var, p00)
            p11 = np.where(new, np.where(has_v, speed_var, TRACK_INIT_SPEED_VAR), p11)
            p22 = np.where(new, TRACK_INIT_ACCEL_VAR, p22)
            p01, p02, p12 = (np.where(new, 0.0, v) for v in (p01, p02, p12))
        state = [x0, x1, x2]
        cov = [p00, p01, p02, p11, p12, p22]
        _kf_scalar_update(state, cov, 0, s_meas, s_var, fresh)
        use_v = has_v & fresh
        if use_v.any():
            _kf_scalar_update(state, cov, 1, np.where(use_v, speed_mps, 0.0), np.where(use_v, speed_var, 1.0), use_v)
        for name, value in zip(FILTER_FIELDS, state + cov):
            getattr(self, name)[index] = value
        self.t[index] = t_s
        self.xy[index] = xy_m
        self.cov[index] = cov_m2
        self.heading[index] = heading_rad

    def ingest(self, time_s: float, outcome: RadioOutcome, index: np.ndarray, heading_rad: np.ndarray,
               antenna_pos_m: np.ndarray, rsu_pos_m: np.ndarray, doppler: bool = True) -> np.ndarray:
        """Fuse one short-term slot's detections into the tracks (MODEL 6): the radio layer's fused position and,
        with ``doppler``, the speed along each vehicle's heading from its radial speeds (``sensing.speed_along``;
        without Doppler the filter runs on positions alone, as the benchmarks that report no speed).

        ``outcome`` is over the slot's V_a vehicles; ``index``, ``heading_rad`` (V_a,) and ``antenna_pos_m``
        (V_a, 3) are theirs. Returns the positions (into the V_a vehicles) whose estimate was valid."""
        valid = np.flatnonzero(outcome.est_valid)
        det = np.flatnonzero(outcome.detected)
        if det.size == 0 or valid.size == 0:
            return valid[:0]
        n_a = index.size
        speed = np.zeros(n_a)
        speed_var = np.full(n_a, np.inf)
        if doppler:
            pv = outcome.pair_veh[det]
            offset = antenna_pos_m[pv] - rsu_pos_m[outcome.pair_rsu[det]]
            cosine = travel_cosine(offset, heading_rad[pv])
            speed, speed_var = speed_along(pv, outcome.vr_hat_mps[det], outcome.var_vr_m2ps2[det], cosine, n_a)
        self.update(index[valid], time_s, outcome.est_xy_m[valid], outcome.est_cov_xy_m2[valid], heading_rad[valid],
                    speed[valid], speed_var[valid])
        return valid

    def lookup(self, index: np.ndarray) -> tuple[np.ndarray, Estimates]:
        """(found (n,) bool, estimates in order: latest position, filtered speed and acceleration with their
        variances; vehicles never sensed hold NaN and time −inf)."""
        self.ensure(index)
        t = self.t[index]
        found = np.isfinite(t)
        nan = np.where(found, 1.0, np.nan)
        return found, Estimates(self.xy[index], self.cov[index], self.x1[index] * nan, self.p11[index] * nan,
                                self.x2[index] * nan, t, SOURCE_ISAC, self.p22[index] * nan)


    def predict_xy(self, index: np.ndarray, time_s: float, heading_rad: np.ndarray, max_age_s: float
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Where the RSUs expect the vehicles ``index`` (n,) at ``time_s``: the latest fused position moved on at the
        filtered speed along ``heading_rad`` (n,) (the lane direction, known from the map). Returns (fresh (n,)
        bool: a track updated within ``max_age_s``, xy (n, 2), NaN where not fresh)."""
        found, est = self.lookup(index)
        age = time_s - est.time_s
        fresh = found & (age <= max_age_s)
        xy = np.full((index.size, 2), np.nan)
        if fresh.any():
            h = np.stack([np.cos(heading_rad[fresh]), np.sin(heading_rad[fresh])], axis=1)
            xy[fresh] = est.xy_m[fresh] + (est.speed_mps[fresh] * age[fresh])[:, None] * h
        return fresh, xy


_COV_INDEX = ((0, 1, 2), (1, 3, 4), (2, 4, 5))
"""Position of P[i][j] in the packed upper triangle (ss, sv, sa, vv, va, aa)."""


def _kf_scalar_update(state: list, cov: list, comp: int, z: np.ndarray, r: np.ndarray, use: np.ndarray) -> None:
    """In-place scalar Kalman update of state component ``comp`` with measurement z (variance r) where ``use``;
    ``state`` is [x0, x1, x2] and ``cov`` the packed upper triangle, arrays (n,)."""
    col = [cov[_COV_INDEX[i][comp]] for i in range(3)]
    scale = np.where(use, 1.0 / (col[comp] + r), 0.0)
    gain = [ci * scale for ci in col]
    innovation = z - state[comp]
    for i in range(3):
        state[i] = state[i] + gain[i] * innovation
    for i in range(3):
        for j in range(i, 3):
            cov[_COV_INDEX[i][j]] = cov[_COV_INDEX[i][j]] - gain[i] * col[j]


TRACK_JERK_PSD = 2.0
"""White-jerk spectral density of the track filter [m²/s⁵]: accelerations change by ~1.4 m/s² in a second."""
TRACK_RESET_S = 1.0
"""A track not updated for this long restarts [s]."""
TRACK_RESET_RAD = 0.2
"""A track whose vehicle turned by more than this restarts [rad]."""
TRACK_INIT_SPEED_VAR = 100.0
"""Prior speed variance of a new track without a speed measurement [m²/s²]."""
TRACK_INIT_ACCEL_VAR = 4.0
"""Prior acceleration variance of a new track [m²/s⁴]."""

FILTER_FIELDS = ("x0", "x1", "x2", "p00", "p01", "p02", "p11", "p12", "p22")
"""The track filter's state (s, ϑ, z) as x0, x1, x2 and the upper triangle of its covariance as p00 … p22."""
TRACK_COLUMNS = {"t": Column(fill=-np.inf), "xy": Column((2,), fill=np.nan), "cov": Column((2, 2), fill=np.nan),
                 "heading": Column(), **{name: Column() for name in FILTER_FIELDS}}
"""Per-vehicle columns of :class:`NetworkTracks` (time −inf: never sensed)."""
KNOWLEDGE_COLUMNS = {"t": Column(fill=-np.inf), "xy": Column((2,)), "var_pos": Column(fill=np.inf), "speed": Column(),
                     "speed_var": Column(fill=np.inf), "accel": Column(fill=np.nan), "accel_var": Column(fill=np.inf),
                     "source": Column(dtype=np.int8, fill=0)}
"""Per-(CAV, target) columns of :class:`Perception` (time −inf: nothing known)."""


class Perception(GrowableColumns):
    """Per-CAV knowledge store, on-board sensor and leader view (module docstring).

    Vehicles are identified by their stable run index (``registry.VehicleRegistry``) so that every lookup is an
    array operation.
    """

    def __init__(self, cfg: PerceptionConfig, rng: np.random.Generator, capacity: int = 4096) -> None:
        self.cfg = cfg
        self.rng = rng
        self._pairs = PairIndex()
        super().__init__(KNOWLEDGE_COLUMNS, capacity)
        self.tracks = NetworkTracks()
        self.delivered_items = 0

    def receive(self, cav_index: np.ndarray, target_index: np.ndarray, est: Estimates) -> None:
        """Store delivered items: CAV ``cav_index[i]`` now knows ``est[i]`` about ``target_index[i]``.

        A newer item replaces an older one for the same pair (the network's track already fuses all sensing).
        """
        if len(cav_index) == 0:
            return
        keys = PairIndex.key(cav_index, target_index)
        rows, used = self._pairs.ensure(keys)
        self.ensure(used - 1)
        newer = est.time_s >= self.t[rows]
        rows, sel = rows[newer], np.flatnonzero(newer)
        self.t[rows] = est.time_s[sel]
        self.xy[rows] = est.xy_m[sel]
        self.var_pos[rows] = 0.5 * np.trace(est.cov_xy_m2[sel], axis1=1, axis2=2)
        self.speed[rows] = est.speed_mps[sel]
        self.speed_var[rows] = est.speed_var_m2ps2[sel]
        self.accel[rows] = est.accel_mps2[sel]
        self.accel_var[rows] = 0.0 if est.accel_var_m2ps4 is None else est.accel_var_m2ps4[sel]
        self.source[rows] = est.source
        self.delivered_items += len(keys)

    def forget(self, vehicle_index: np.ndarray) -> None:
        """Drop every pair involving these vehicles (they left the network)."""
        rows = self._pairs.drop_vehicles(np.asarray(vehicle_index, np.int64))
        self.t[rows] = -np.inf

    def knowledge(self, cav_index: np.ndarray, target_index: np.ndarray) -> tuple[np.ndarray, Estimates]:
        """(found (n,), what each CAV knows about each target: position, speed, time; NaN where unknown)."""
        rows = self._pairs.find(PairIndex.key(cav_index, target_index))
        found = rows >= 0
        r = np.maximum(rows, 0)
        nan = np.where(found, 1.0, np.nan)
        var = self.var_pos[r] * nan
        cov = np.zeros((rows.size, 2, 2))
        cov[:, 0, 0] = cov[:, 1, 1] = var
        return found, Estimates(self.xy[r] * nan[:, None], cov, self.speed[r] * nan, self.speed_var[r] * nan,
                                self.accel[r] * nan, np.where(found, self.t[r], -np.inf), SOURCE_ISAC)

    def knowledge_age_s(self, time_s: float, cav_index: np.ndarray, target_index: np.ndarray) -> np.ndarray:
        """Age of each CAV's information about each target (inf if none), shape (n,)."""
        rows = self._pairs.find(PairIndex.key(cav_index, target_index))
        return np.where(rows >= 0, time_s - self.t[np.maximum(rows, 0)], np.inf)

    # --------------------------------------------------------------------------------------------- sensing
    def onboard(self, snap: TrafficSnapshot, cav_rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """On-board measurement of the leader's gap and speed, (n_cav,) each, NaN outside the range."""
        gap = snap.gap_m[cav_rows]
        lead = snap.leader_index[cav_rows]
        visible = (lead >= 0) & (gap <= self.cfg.onboard_range_m)
        noise = self.rng.standard_normal((cav_rows.size, 2))
        lead_speed = snap.speed_mps[np.maximum(lead, 0)]
        g = np.where(visible, gap + self.cfg.onboard_sigma_pos_m * noise[:, 0], np.nan)
        v = np.where(visible, lead_speed + self.cfg.onboard_sigma_speed_mps * noise[:, 1], np.nan)
        return g, v

    def leader_view(self, snap: TrafficSnapshot, cav_rows: np.ndarray, vehicle_index: np.ndarray) -> LeaderView:
        """Each CAV's fused belief about its predecessor at the snapshot time (MODEL 7: what it knows).

        ``vehicle_index`` (V,) maps the snapshot's rows to stable vehicle indices."""
        t_now = snap.time_s
        g_on, v_on = self.onboard(snap, cav_rows)
        var_g_on = np.where(np.isfinite(g_on), self.cfg.onboard_sigma_pos_m**2, np.inf)
        var_v_on = np.where(np.isfinite(v_on), self.cfg.onboard_sigma_speed_mps**2, np.inf)
        lead = snap.leader_index[cav_rows]
        rows = self._pairs.find(PairIndex.key(vehicle_index[cav_rows], vehicle_index[np.maximum(lead, 0)]))
        have = (rows >= 0) & (lead >= 0)
        r = np.maximum(rows, 0)
        age = np.where(have, t_now - self.t[r], np.inf)
        have &= age <= self.cfg.max_age_s
        age = np.where(have, age, 0.0)
        heading = snap.heading_rad[cav_rows]
        h = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        accel = np.where(have, self.accel[r], np.nan)
        accel_var = np.where(have & np.isfinite(accel), self.accel_var[r] + TRACK_JERK_PSD * age, np.inf)
        a0 = np.nan_to_num(accel)
        speed_pred = self.speed[r] + a0 * age
        travel = self.speed[r] * age + 0.5 * a0 * age**2
        own_front = snap.pos_m[cav_rows, :2] + 0.5 * snap.length_m[cav_rows, None] * h
        lead_len = snap.length_m[np.maximum(lead, 0)]
        lead_back = self.xy[r] + (travel - 0.5 * lead_len)[:, None] * h
        gap_st = np.einsum("ij,ij->i", lead_back - own_front, h)
        var_pos, var_speed = _inflate(self.var_pos[r], self.speed_var[r], age)
        var_g_st = np.where(have, var_pos, np.inf)
        var_v_st = np.where(have, var_speed, np.inf)
        gap, var_g = _fuse(g_on, var_g_on, np.where(have, gap_st, np.nan), var_g_st)
        speed, var_v = _fuse(v_on, var_v_on, np.where(have, speed_pred, np.nan), var_v_st)
        source = (np.where(np.isfinite(g_on), SOURCE_ONBOARD, 0)
                  | np.where(have, self.source[r], 0)).astype(np.int8)
        newest = np.where(np.isfinite(g_on), 0.0, np.where(have, age, np.inf))
        return LeaderView(gap, var_g, speed, var_v, accel, newest, source, accel_var)

    def leader_view_extrapolated(self, view: LeaderView, own_speed_mps: np.ndarray, elapsed_s: float) -> LeaderView:
        """The view after ``elapsed_s`` at constant velocities (MODEL 1), for the CAV-view safety metrics."""
        gap = view.gap_m - (own_speed_mps - view.speed_mps) * elapsed_s
        return LeaderView(gap, view.gap_var_m2, view.speed_mps, view.speed_var_m2ps2, view.accel_mps2,
                          view.age_s + elapsed_s, view.source, view.accel_var_m2ps4)


def _fuse(a: np.ndarray, var_a: np.ndarray, b: np.ndarray, var_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-variance fusion of two estimates; NaN/inf-variance inputs are ignored. Shapes (n,)."""
    wa = np.where(np.isfinite(a) & np.isfinite(var_a), 1.0 / np.maximum(var_a, 1e-12), 0.0)
    wb = np.where(np.isfinite(b) & np.isfinite(var_b), 1.0 / np.maximum(var_b, 1e-12), 0.0)
    w = wa + wb
    with np.errstate(invalid="ignore", divide="ignore"):
        value = (wa * np.nan_to_num(a) + wb * np.nan_to_num(b)) / w
        var = 1.0 / w
    return np.where(w > 0, value, np.nan), np.where(w > 0, var, np.inf)


def v2x_estimates(snap: TrafficSnapshot, rows: np.ndarray, accel_cmd_mps2: np.ndarray) -> Estimates:
    """Broadcast states of the CAVs at ``rows`` (exact: a CAV knows itself), with the acceleration it reports."""
    n = rows.size
    return Estimates(snap.pos_m[rows, :2].copy(), np.zeros((n, 2, 2)), snap.speed_mps[rows].copy(), np.zeros(n),
                     np.asarray(accel_cmd_mps2, float), np.full(n, snap.time_s), SOURCE_V2X)
