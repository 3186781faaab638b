"""Candidate sets and the value of information of each long-term slot (MODEL 8, ŝ_v).

:class:`Selection` owns the two VoI trackers (``voi/``): the short-term one scores HDV candidates (sensing
reports), the long-term one scores CAV broadcasts. Once per long-term slot it forms each CAV's candidates, adds one
sample per (CAV, candidate) pair, re-estimates the VoI every ``voi.rescore_every_s`` and marks ŝ_v (VoI ≥ DL_th).

What enters (MODEL 8): the targets y and the own state x_v are the CAV's own view (its believed predecessor,
``perception.leader_view``); the candidate's state x_c is what the network knows of it (its fresh track, relative
to the CAV's lane) and the state of the link that would deliver it. Never the truth: a candidate the network has
no fresh track of contributes no sample (and has no VoI yet: the policy's fallback rule ranks it). The candidates
carry the network's tracks themselves (``Candidates.track_x``/``track_p``, predicted to τ): what a report would
deliver, from which the policies compute the decision VoI of MODEL 8.1 (``control/decision_voi.py``). A policy that
reads no spacing VoI (``sim.types.needs_spacing_voi``) leaves the short-term tracker unsampled.

* Short term, per (CAV, HDV candidate): y = (e, ẽ) of the CAV H_voi later; x_v = (ϑ_v, e, ẽ) now;
  x_c = (gap, lane offset, speed along the lane, lateral speed, log(1 + last rate / 1 Mbit/s)).
* Long term, per (CAV, CAV broadcast): y = its predecessor's (acceleration, lateral speed) H_voi later; x_v = (u, ψ,
  e, ẽ) now; x_c = the broadcasting CAV's (u, gap, speed, acceleration), which the network knows exactly (CAVs
  report their state).

The gap of (e, ẽ) is capped at the long on-board range, so "no predecessor" is the capped gap with ẽ = 0 and the
targets are always defined and bounded.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from isac_cosim import safety
from isac_cosim.config import Config
from isac_cosim.growable import IndexedValues, PairIndex
from isac_cosim.radio.sensing import detection_range_m
from isac_cosim.sim.neighbours import lookup, smallest
from isac_cosim.sim.perception import relative_to
from isac_cosim.sim.perception.network import NetworkTracks
from isac_cosim.sim.types import Candidates, KnownVehicles, LeaderView, Observers, Relative
from isac_cosim.traffic.snapshot import TrafficSnapshot
from isac_cosim.voi import VoITracker

BROADCAST_SLOTS = 4
"""Candidate CAV broadcasts per CAV (MODEL 8 long-term candidates): the nearest CAVs ahead, the nearest in its lane
first."""


@dataclass
class SelectionInputs:
    """What :meth:`Selection.update` reads from the rest of the co-simulation in one long-term slot."""

    vidx: np.ndarray
    """(V,) stable vehicle index of each snapshot row."""
    rate_rows: np.ndarray
    """(V,) each vehicle's downlink rate in the last short-term slot [bit/s]."""
    last_u: IndexedValues
    """The last acceleration command of each CAV, by vehicle index."""
    heading_rel_rad: np.ndarray
    """(n_cav,) heading of each CAV relative to its lane (MODEL 7 state ψ)."""
    knowledge_age_s: Callable[[float, np.ndarray, np.ndarray], np.ndarray]
    """(time, cav index (n,), target index (n,)) → age of the CAV's information about the target (inf if none)."""
    tracks: NetworkTracks
    """The network's tracks (candidate features)."""
    observers: Observers
    """The CAVs' own poses."""
    known: KnownVehicles
    """The CAVs' own tracks (sorted by (CAV, target)): where a CAV knows a candidate, its own estimate orders the
    candidate and gives its TTC."""
    relative: Relative
    """``known`` in the CAVs' lane frames."""
    rsu_pos_m: np.ndarray
    """(R, 3) RSU positions (the acquisition coverage)."""
    slot_number: int
    spacing_voi: bool = True
    """Estimate the spacing VoI of the HDV candidates (``sim.types.needs_spacing_voi``); False leaves
    ``Candidates.voi_bits`` NaN and ``selected`` False, and their tracker unsampled."""


def view_targets(leader: LeaderView, speed_mps: np.ndarray, cap_gap_m: float, cfg: Config) -> np.ndarray:
    """(n, 2) the CAV's (e, ẽ) from its own view, gap capped at ``cap_gap_m``: no predecessor is the capped gap with
    ẽ = 0 (MODEL 8)."""
    known = np.isfinite(leader.gap_m) & np.isfinite(leader.speed_mps)
    gap = np.where(known, np.minimum(leader.gap_m, cap_gap_m), cap_gap_m)
    e = safety.spacing_error_m(gap, speed_mps, cfg.safety)
    ev = np.where(known, speed_mps - np.nan_to_num(leader.speed_mps), 0.0)
    return np.stack([e, ev], axis=1)


class Selection:
    """Candidates and VoI (module docstring)."""

    def __init__(self, config: Config, long_slot_s: float) -> None:
        self.config = config
        v = config.voi
        horizon = max(1, int(round(v.horizon_s / long_slot_s)))
        self.voi_short = VoITracker.from_config(v, own_dim=3, cand_dim=5, target_dim=2, horizon_slots=horizon,
                                                floor=np.array([v.floor_gap_m, v.floor_speed_mps]), capacity=4096)
        self.voi_long = VoITracker.from_config(v, own_dim=4, cand_dim=4, target_dim=2, horizon_slots=horizon,
                                               floor=np.array([v.floor_accel_mps2, v.floor_lateral_mps]),
                                               capacity=2048)
        self.rescore_every = max(1, int(round(v.rescore_every_s / long_slot_s)))
        self.coverage_m = detection_range_m(config.radio, config.radio.sense_rus)
        """Acquisition: HDVs within this 3-D distance of an RSU are known to the network (MODEL 1, 6)."""

    def forget(self, vehicle_index: np.ndarray) -> None:
        """Drop every pair involving these vehicles (they left the network)."""
        for tracker in (self.voi_short, self.voi_long):
            tracker.forget_vehicles(vehicle_index)

    def update(self, snap: TrafficSnapshot, cav_rows: np.ndarray, leader: LeaderView, state: SelectionInputs
               ) -> tuple[Candidates, np.ndarray, np.ndarray]:
        """Candidates and the two VoI trackers (module docstring), sampled once per long-term slot."""
        cfg = self.config
        n_cav = cav_rows.size
        c_slots = cfg.agents.n_candidates
        obs = state.observers
        vidx = state.vidx
        hdv = np.flatnonzero(~snap.is_cav)
        if hdv.size and state.rsu_pos_m.size:
            d = np.linalg.norm(snap.pos_m[hdv, None, :] - state.rsu_pos_m[None], axis=2)
            hdv = hdv[(d <= self.coverage_m).any(axis=1)]
        h = np.stack([np.cos(obs.lane_heading_rad), np.sin(obs.lane_heading_rad)], axis=1)
        rows, acq_gap = candidate_hdvs(obs.xy_m, h, obs.length_m, snap.pos_m[hdv, :2], snap.length_m[hdv], c_slots,
                                       cfg.perception.share_range_m, cfg.perception.candidate_lateral_m)
        cand_rows = lookup(hdv, rows)
        valid = cand_rows >= 0
        pc, pk = np.nonzero(valid)
        cand_pair = cand_rows[pc, pk]
        target_index = vidx[cand_pair]
        fresh, x, p = state.tracks.predict(target_index, snap.time_s, cfg.perception.max_age_s)
        size = np.stack([state.tracks.length[target_index], state.tracks.width[target_index]], axis=1)
        # Everything below is per (CAV, candidate) pair (P,), in the order of (pc, pk); the (n_cav, C) outputs are
        # filled once, at each pair's place in the CAV's distance order (the cells without a pair keep their fill).
        # The network's lane-frame view of the pairs it tracks (NaN elsewhere):
        gap_net, lat_net, speed_net, lat_speed_net = np.full((4, pc.size), np.nan)
        if fresh.any():
            f = np.flatnonzero(fresh)
            rel = relative_to(KnownVehicles(pc[f], target_index[f], np.nan_to_num(x[f]), np.nan_to_num(p[f]),
                                            size[f, 0], size[f, 1], np.zeros(f.size, np.int8), np.zeros(f.size)),
                              obs)
            gap_net[f], lat_net[f], speed_net[f] = rel.gap_m, rel.lane_offset_m, rel.speed_mps
            lat_speed_net[f] = rel.lateral_speed_mps
        own_gap, own_cand_speed = self._own_estimates(state, pc, target_index)
        mine = np.isfinite(own_gap)
        gap_est = np.where(mine, own_gap, gap_net)
        speed_est = np.where(mine, own_cand_speed, speed_net)
        estimated = mine | fresh
        shape = (n_cav, c_slots)
        distance = np.full(shape, np.inf)
        distance[pc, pk] = np.where(estimated, gap_est, acq_gap[pc, pk])
        order = np.argsort(distance, axis=1, kind="stable")
        place = np.empty(shape, np.int64)
        np.put_along_axis(place, order, np.arange(c_slots)[None, :], axis=1)
        sk = place[pc, pk]
        own_speed = obs.speed_mps
        ttc = np.where(estimated, safety.time_to_collision_s(np.nan_to_num(gap_est), own_speed[pc],
                                                             np.nan_to_num(speed_est)), np.inf)
        own_err = view_targets(leader, own_speed, cfg.perception.range_long_m, cfg)
        bits = np.full(pc.size, np.nan)
        if state.spacing_voi:
            own = np.concatenate([own_speed[:, None], own_err], axis=1)
            rate = state.rate_rows[cav_rows]
            keys = PairIndex.key(vidx[cav_rows[pc]], target_index)
            features = np.stack([gap_net, lat_net, speed_net, lat_speed_net, np.log1p(rate[pc] / 1e6)], axis=1)
            self.voi_short.observe(keys, own[pc], features, own_err[pc])
            if pc.size:
                bits = self._scores(self.voi_short, keys, state.slot_number)
        age = (state.knowledge_age_s(snap.time_s, vidx[cav_rows[pc]], target_index) if pc.size
               else np.zeros(0))

        def placed(values: np.ndarray, fill: float | bool | int, dtype: type = np.float64) -> np.ndarray:
            out: np.ndarray = np.full(shape + values.shape[1:], fill, dtype)
            out[pc, sk] = values
            return out

        candidates = Candidates(placed(cand_pair, -1, np.int64), np.take_along_axis(distance, order, axis=1),
                                placed(distance[pc, pk] >= 0, False, bool), placed(fresh, False, bool),
                                placed(lat_net, np.nan), placed(speed_net, np.nan), placed(lat_speed_net, np.nan),
                                placed(bits, np.nan),
                                placed(bits >= cfg.voi.threshold_bits, False, bool),  # NaN: not selected
                                placed(age, np.inf), placed(ttc, np.inf), placed(x, np.nan), placed(p, np.nan),
                                placed(size, np.nan))
        bc_rows, bc_voi = self._broadcast_candidates(snap, cav_rows, leader, own_err, state)
        return candidates, bc_rows, bc_voi

    @staticmethod
    def _own_estimates(state: SelectionInputs, pc: np.ndarray, target_index: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
        """(gap, speed) (P,) of each (CAV ``pc``, candidate ``target_index``) pair from the CAV's own live track of
        it (NaN where it has none)."""
        gap = np.full(pc.size, np.nan)
        speed = np.full(pc.size, np.nan)
        known, rel = state.known, state.relative
        if known.size and pc.size:
            keys = PairIndex.key(known.cav, known.target_index)
            want = PairIndex.key(pc, target_index)
            pos = np.minimum(np.searchsorted(keys, want), keys.size - 1)
            hit = keys[pos] == want
            gap[hit] = rel.gap_m[pos[hit]]
            speed[hit] = rel.speed_mps[pos[hit]]
        return gap, speed

    def _broadcast_candidates(self, snap: TrafficSnapshot, cav_rows: np.ndarray, leader: LeaderView,
                              own_err: np.ndarray, state: SelectionInputs) -> tuple[np.ndarray, np.ndarray]:
        """Long-term candidates: column 0 the nearest CAV ahead in the CAV's lane (−1 if none), then the other nearest
        CAVs ahead or alongside within the share range (MODEL 8 long-term VoI). CAV states are the network's exact
        knowledge (CAVs report themselves)."""
        cfg = self.config
        obs = state.observers
        h = np.stack([np.cos(obs.lane_heading_rad), np.sin(obs.lane_heading_rad)], axis=1)
        cav_xy = snap.pos_m[cav_rows, :2]
        rows, gap = candidate_hdvs(cav_xy, h, obs.length_m, cav_xy, snap.length_m[cav_rows], BROADCAST_SLOTS + 1,
                                   cfg.perception.share_range_m, cfg.perception.candidate_lateral_m)
        rows = np.where(rows == np.arange(cav_rows.size)[:, None], -1, rows)
        bc = lookup(cav_rows, rows)
        rel = snap.pos_m[np.maximum(bc, 0), :2] - cav_xy[:, None, :]
        lateral = np.einsum("ncj,nj->nc", rel, np.stack([-h[:, 1], h[:, 0]], axis=1)) + obs.lateral_offset_m[:, None]
        in_lane = (bc >= 0) & (np.abs(lateral) < 0.5 * obs.lane_width_m[:, None]) & (gap >= 0)
        first = np.where(in_lane.any(axis=1), np.take_along_axis(bc, np.argmax(in_lane, axis=1)[:, None], 1)[:, 0],
                         -1)
        rest = np.where(bc == first[:, None], -1, bc)
        rest = np.take_along_axis(rest, np.argsort(rest < 0, axis=1, kind="stable"), axis=1)
        bc = np.concatenate([first[:, None], rest], axis=1)[:, :BROADCAST_SLOTS]
        pc, pk = np.nonzero(bc >= 0)
        voi = np.full(bc.shape, np.nan)
        if pc.size:
            vidx = state.vidx
            u_own = state.last_u.get(vidx[cav_rows])
            own = np.concatenate([np.stack([u_own, state.heading_rel_rad], axis=1), own_err], 1)
            b = bc[pc, pk]
            rel_b = snap.pos_m[b, :2] - cav_xy[pc]
            gap_b = np.einsum("nj,nj->n", rel_b, h[pc]) - 0.5 * (snap.length_m[b] + obs.length_m[pc])
            feat = np.stack([state.last_u.get(vidx[b]), gap_b, snap.speed_mps[b], snap.accel_mps2[b]], axis=1)
            known = np.isfinite(leader.gap_m)
            lateral = np.zeros(leader.gap_m.shape) if leader.lateral_speed_mps is None else leader.lateral_speed_mps
            target = np.stack([np.where(known, np.nan_to_num(leader.accel_mps2), 0.0),
                               np.where(known, np.nan_to_num(lateral), 0.0)], axis=1)
            keys = PairIndex.key(vidx[cav_rows[pc]], vidx[b])
            self.voi_long.observe(keys, own[pc], feat, target[pc])
            voi[pc, pk] = self._scores(self.voi_long, keys, state.slot_number)
        return bc, voi

    def _scores(self, tracker: VoITracker, keys: np.ndarray, slot_number: int) -> np.ndarray:
        """VoI bits of the pairs: re-estimated every ``voi.rescore_every_s``, else each pair's last estimate."""
        bits, _, _ = tracker.scores(keys, refresh=slot_number % self.rescore_every == 0)
        return bits


def candidate_hdvs(cav_xy: np.ndarray, cav_heading: np.ndarray, cav_len: np.ndarray, hdv_xy: np.ndarray,
                   hdv_len: np.ndarray, k: int, max_gap_m: float, max_lateral_m: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Candidates of each CAV: vehicles ahead or alongside (bumper-to-bumper gap along the CAV's lane direction
    ``cav_heading`` (n, 2) in [−(L_cav + L_hdv), ``max_gap_m``], i.e. their front ahead of the CAV's rear), within
    ``max_lateral_m`` of its axis, the ≤ k smallest gaps first. Returns (idx (n, k) −1-padded, gap (n, k)
    inf-padded; negative gaps are alongside).

    Only vehicles within |Δx| ≤ hypot(max_gap + longest half-lengths, max_lateral) can qualify (the x-sorted window
    of :func:`~isac_cosim.sim.neighbours.x_window`). The gaps and the k smallest are one compiled pass
    (:func:`_candidate_kernel`, numba; its plain NumPy reference, :func:`_candidates_plain`, is what
    ``tests/sim/test_selection.py`` compares it with). Where two qualifying gaps of a CAV are equal, the order
    among them is the plain search's (``np.argpartition``'s), so those CAVs go through :func:`_candidates_plain`.
    """
    n, m = cav_xy.shape[0], hdv_xy.shape[0]
    if n == 0 or m == 0 or k == 0:
        return np.full((n, k), -1, np.int64), np.full((n, k), np.inf)
    reach = float(np.hypot(max_gap_m + 0.5 * (cav_len.max() + hdv_len.max()), max_lateral_m)) + 1e-6
    cav_xy, cav_heading, hdv_xy = (np.ascontiguousarray(a, np.float64) for a in (cav_xy, cav_heading, hdv_xy))
    cav_len, hdv_len = np.ascontiguousarray(cav_len, np.float64), np.ascontiguousarray(hdv_len, np.float64)
    order = np.argsort(hdv_xy[:, 0], kind="stable")
    xs = hdv_xy[order, 0]
    lo = np.searchsorted(xs, cav_xy[:, 0] - reach, side="left")
    hi = np.searchsorted(xs, cav_xy[:, 0] + reach, side="right")
    idx = np.full((n, k), -1, np.int64)
    gap = np.full((n, k), np.inf)
    tie = np.zeros(n, np.bool_)
    _candidate_kernel(cav_xy, cav_heading, cav_len, hdv_xy, hdv_len, order, lo, hi, float(max_gap_m),
                      float(max_lateral_m), idx, gap, tie)
    if tie.any():
        rows = np.flatnonzero(tie)
        idx[rows], gap[rows] = _candidates_plain(cav_xy, cav_heading, cav_len, hdv_xy, hdv_len, k, max_gap_m,
                                                 max_lateral_m, order, lo, hi, rows)
    return idx, gap


def _candidates_plain(cav_xy: np.ndarray, cav_heading: np.ndarray, cav_len: np.ndarray, hdv_xy: np.ndarray,
                      hdv_len: np.ndarray, k: int, max_gap_m: float, max_lateral_m: float, order: np.ndarray,
                      lo: np.ndarray, hi: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`candidate_hdvs` in plain NumPy for the CAVs ``rows`` (r,): the window of each (the x-sorted HDVs
    ``order`` (m,) from ``lo`` (n,) to ``hi`` (n,), padded to the widest window of all n CAVs), its gaps, and
    :func:`~isac_cosim.sim.neighbours.smallest`. Returns (idx (r, k), gap (r, k))."""
    w = int((hi - lo).max())
    pos = lo[rows, None] + np.arange(w)
    inside = pos < hi[rows, None]
    cols = order[np.minimum(pos, order.size - 1)]
    cx, cy, h, cl = cav_xy[rows, 0, None], cav_xy[rows, 1, None], cav_heading[rows], cav_len[rows, None]
    dx = hdv_xy[cols, 0] - cx
    dy = hdv_xy[cols, 1] - cy
    along = dx * h[:, 0, None] + dy * h[:, 1, None]
    lateral = dy * h[:, 0, None] - dx * h[:, 1, None]
    gap = along - 0.5 * (cl + hdv_len[cols])
    ok = inside & (gap >= -(cl + hdv_len[cols])) & (gap <= max_gap_m)
    ok &= np.abs(lateral) <= max_lateral_m
    return smallest(np.where(ok, gap, np.inf), cols, k)


@numba.njit(cache=True)
def _candidate_kernel(cav_xy: np.ndarray, heading: np.ndarray, cav_len: np.ndarray, hdv_xy: np.ndarray,
                      hdv_len: np.ndarray, order: np.ndarray, lo: np.ndarray, hi: np.ndarray, max_gap_m: float,
                      max_lateral_m: float, idx_out: np.ndarray, gap_out: np.ndarray, tie_out: np.ndarray) -> None:
    """Per CAV i: the gaps of the HDVs ``order[lo[i]:hi[i]]`` (the plain search's arithmetic), the k smallest
    qualifying ones by insertion into idx_out[i]/gap_out[i] (k,) (pre-filled −1 / inf); tie_out[i] where two
    qualifying gaps that decide the result are equal."""
    k = idx_out.shape[1]
    for i in range(cav_xy.shape[0]):
        cx, cy = cav_xy[i, 0], cav_xy[i, 1]
        h0, h1 = heading[i, 0], heading[i, 1]
        cl = cav_len[i]
        filled = 0
        for j in range(lo[i], hi[i]):
            c = order[j]
            dx = hdv_xy[c, 0] - cx
            dy = hdv_xy[c, 1] - cy
            along = dx * h0 + dy * h1
            lateral = dy * h0 - dx * h1
            g = along - 0.5 * (cl + hdv_len[c])
            if not (g >= -(cl + hdv_len[c]) and g <= max_gap_m and abs(lateral) <= max_lateral_m):
                continue
            if filled == k:
                if g == gap_out[i, k - 1]:
                    tie_out[i] = True
                if g >= gap_out[i, k - 1]:
                    continue
                filled -= 1
            s = filled
            while s > 0 and gap_out[i, s - 1] > g:
                gap_out[i, s] = gap_out[i, s - 1]
                idx_out[i, s] = idx_out[i, s - 1]
                s -= 1
            if s > 0 and gap_out[i, s - 1] == g:
                tie_out[i] = True
            gap_out[i, s] = g
            idx_out[i, s] = c
            filled += 1
