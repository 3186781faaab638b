"""Candidate sets and the value of information of each long-term slot (MODEL 8, ŝ_v).

:class:`Selection` owns the two VoI trackers (``voi/``): the short-term one scores HDV candidates (sensing
reports), the long-term one scores CAV broadcasts. Once per long-term slot it forms each CAV's candidates, adds one
sample per (CAV, candidate) pair, re-estimates the VoI every ``voi.rescore_every_s`` and marks ŝ_v (VoI ≥ DL_th).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from isac_cosim import safety
from isac_cosim.config import Config
from isac_cosim.sim.types import Candidates, LeaderView
from isac_cosim.growable import IndexedValues
from isac_cosim.sim.records import RunStats
from isac_cosim.traffic.snapshot import TrafficSnapshot
from isac_cosim.voi import VoITracker

BROADCAST_SLOTS = 4
"""Candidate CAV broadcasts per CAV (MODEL 8 long-term candidates): the CAVs nearest ahead, leader first."""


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
    stats: RunStats
    slot_number: int


class Selection:
    """Candidates and VoI (module docstring)."""

    def __init__(self, config: Config, long_slot_s: float) -> None:
        self.config = config
        # Start with room for a paper-scale run's pairs (~2 k short, ~1 k long; zero pages cost nothing until used):
        # each doubling copies every window.
        self.voi_short = VoITracker.from_config(config.voi, own_dim=4, cand_dim=4, target_dim=2, capacity=4096)
        self.voi_long = VoITracker.from_config(config.voi, own_dim=4, cand_dim=4, target_dim=2, capacity=2048)
        self.rescore_every = max(1, int(round(config.voi.rescore_every_s / long_slot_s)))

    def forget(self, vehicle_ids: list[str]) -> None:
        """Drop every pair involving these vehicles (they left the network)."""
        for vid in vehicle_ids:
            for tracker in (self.voi_short, self.voi_long):
                tracker.forget(vid)
                tracker.forget_candidate(vid)

    def update(self, snap: TrafficSnapshot, cav_rows: np.ndarray, cav_ids: tuple[str, ...], leader: LeaderView,
               state: "SelectionInputs") -> tuple[Candidates, np.ndarray, np.ndarray]:
        """Candidates and the two VoI trackers (MODEL 8), sampled once per long-term slot.

        Short-term: y = the CAV's next (e, ẽ) (ground truth, the quantity to predict); x_v = what the CAV knows of
        itself now (speed, and e, ẽ from its own leader view, with a known flag); x_c = the candidate's state
        (gap and lateral offset along the CAV's axis, speed) and the CAV's last downlink rate (channel state).
        Within a long-term slot SUMO does not step (MODEL 1), so (e, ẽ) only changes between long-term slots:
        that is where the samples are taken. Long-term: y = the predecessor's next (acceleration, lateral
        offset); x_v = (u, ψ, e, ẽ) from the CAV's view; x_c = the candidate CAV's (u, gap, speed, acceleration).
        The candidates' states come from the network's full knowledge (the MEC side, which holds every track),
        so the estimates are the value of the information an RSU could send.
        """
        cfg = self.config
        n_cav = cav_rows.size
        c_slots = cfg.agents.n_candidates
        hdv_rows = np.flatnonzero(~snap.is_cav)
        xy = snap.pos_m[:, :2]
        heading = snap.heading_rad
        h = np.stack([np.cos(heading), np.sin(heading)], axis=1)
        rows, dist = ahead_candidates(xy[cav_rows], h[cav_rows], snap.length_m[cav_rows], xy[hdv_rows], snap.length_m[hdv_rows],
                            c_slots, cfg.perception.share_range_m, cfg.perception.candidate_lateral_m)
        cand_rows = lookup(hdv_rows, rows)
        valid = cand_rows >= 0
        rel = xy[np.maximum(cand_rows, 0)] - xy[cav_rows][:, None, :]
        along = np.einsum("ncj,nj->nc", rel, h[cav_rows])
        lateral = np.einsum("ncj,nj->nc", rel, np.stack([-h[cav_rows, 1], h[cav_rows, 0]], axis=1))
        own_speed = snap.speed_mps[cav_rows]
        cand_speed = snap.speed_mps[np.maximum(cand_rows, 0)]
        ttc = np.where(valid, safety.time_to_collision_s(dist, own_speed[:, None], cand_speed), np.inf)
        gap = snap.gap_m[cav_rows]
        lead = snap.leader_index[cav_rows]
        lead_speed = np.where(lead >= 0, snap.speed_mps[np.maximum(lead, 0)], own_speed)
        e = np.where(np.isfinite(gap), safety.spacing_error_m(np.minimum(gap, 1e3), own_speed, cfg.safety), 0.0)
        e_v = safety.velocity_error_mps(own_speed, lead_speed)
        target = np.stack([e, e_v], axis=1)
        known = np.isfinite(leader.gap_m) & np.isfinite(leader.speed_mps)
        e_view = np.where(known, safety.spacing_error_m(np.nan_to_num(leader.gap_m), own_speed, cfg.safety), 0.0)
        ev_view = np.where(known, own_speed - np.nan_to_num(leader.speed_mps), 0.0)
        own_err = np.stack([e_view, ev_view], axis=1)
        own = np.concatenate([own_speed[:, None], own_err, known[:, None]], axis=1)
        rate = state.rate_rows[cav_rows]
        pair_c, pair_k = np.nonzero(valid)
        ids = snap.ids
        cav_keys = [cav_ids[i] for i in pair_c.tolist()]
        cand_keys = ids[cand_rows[pair_c, pair_k]].tolist()
        features = np.stack([along[pair_c, pair_k], lateral[pair_c, pair_k], cand_speed[pair_c, pair_k],
                             np.log1p(rate[pair_c] / 1e6)], axis=1)
        self.voi_short.observe(cav_keys, cand_keys, own[pair_c], features, target[pair_c])
        bits = np.full((n_cav, c_slots), np.nan)
        if pair_c.size:
            bits[pair_c, pair_k] = self._scores(self.voi_short, cav_keys, cand_keys, state.slot_number)
        selected = valid & (np.nan_to_num(bits, nan=-np.inf) >= cfg.voi.threshold_bits)
        state.stats.voi_selected_sum_bits += float(bits[selected].sum())
        state.stats.voi_selected_count += int(selected.sum())
        age = np.full((n_cav, c_slots), np.inf)
        if pair_c.size:
            age[pair_c, pair_k] = state.knowledge_age_s(snap.time_s, state.vidx[cav_rows[pair_c]],
                                                        state.vidx[cand_rows[pair_c, pair_k]])
        candidates = Candidates(cand_rows, np.where(valid, dist, np.inf), valid, bits, selected, age, ttc)
        bc_rows, bc_voi = self._broadcast_candidates(snap, cav_rows, cav_ids, own_err, h, state)
        return candidates, bc_rows, bc_voi

    def _broadcast_candidates(self, snap: TrafficSnapshot, cav_rows: np.ndarray, cav_ids: tuple[str, ...],
                              own_err: np.ndarray, h: np.ndarray, state: "SelectionInputs"
                              ) -> tuple[np.ndarray, np.ndarray]:
        """Long-term candidates: CAVs ahead within the share range, the leader first (MODEL 8 long-term VoI)."""
        n_cav = cav_rows.size
        rows, _ = nearest(snap.pos_m[cav_rows, :2], snap.pos_m[cav_rows, :2], BROADCAST_SLOTS + 1,
                           self.config.perception.share_range_m)
        rows = np.where(rows == np.arange(n_cav)[:, None], -1, rows)
        bc = lookup(cav_rows, rows)
        rel = snap.pos_m[np.maximum(bc, 0), :2] - snap.pos_m[cav_rows, None, :2]
        ahead = np.einsum("ncj,nj->nc", rel, h[cav_rows]) > 0
        bc = np.where(ahead, bc, -1)
        lead = snap.leader_index[cav_rows]
        lead_is_cav = (lead >= 0) & snap.is_cav[np.maximum(lead, 0)]
        first = np.where(lead_is_cav, lead, -1)
        bc = np.where(bc == first[:, None], -1, bc)
        bc = np.concatenate([first[:, None], bc], axis=1)
        order = np.argsort(bc < 0, axis=1, kind="stable")
        bc = np.take_along_axis(bc, order, axis=1)[:, :BROADCAST_SLOTS]
        pc, pk = np.nonzero(bc >= 0)
        voi = np.full(bc.shape, np.nan)
        if pc.size:
            u_own = state.last_u.get(state.vidx[cav_rows])
            own = np.concatenate([np.stack([u_own, state.heading_rel_rad], axis=1), own_err], 1)
            b_ids = snap.ids[bc[pc, pk]].tolist()
            u_b = state.last_u.get(state.vidx[bc[pc, pk]])
            rel_b = snap.pos_m[bc[pc, pk], :2] - snap.pos_m[cav_rows[pc], :2]
            feat = np.stack([u_b, np.einsum("nj,nj->n", rel_b, h[cav_rows[pc]]), snap.speed_mps[bc[pc, pk]],
                             snap.accel_mps2[bc[pc, pk]]], axis=1)
            lead_rows = np.maximum(lead[pc], 0)
            target = np.stack([snap.accel_mps2[lead_rows], snap.lateral_offset_m[lead_rows]], axis=1)
            target[lead[pc] < 0] = 0.0
            keys_c = [cav_ids[i] for i in pc.tolist()]
            self.voi_long.observe(keys_c, b_ids, own[pc], feat, target)
            voi[pc, pk] = self._scores(self.voi_long, keys_c, b_ids, state.slot_number)
        return bc, voi

    def _scores(self, tracker: VoITracker, cav_keys: list[str], cand_keys: list[str], slot_number: int) -> np.ndarray:
        """VoI bits of the pairs: re-estimated every ``voi.rescore_every_s``, else each pair's last estimate."""
        bits, _, _ = tracker.scores(cav_keys, cand_keys, refresh=slot_number % self.rescore_every == 0)
        return bits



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


def _smallest(key: np.ndarray, cols: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ≤ k smallest finite ``key`` (n, w) per row, smallest first: (cols (n, k) −1-padded, key (n, k) inf-padded)."""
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


def ahead_candidates(cav_xy: np.ndarray, cav_heading: np.ndarray, cav_len: np.ndarray, hdv_xy: np.ndarray,
                     hdv_len: np.ndarray, k: int, max_gap_m: float, max_lateral_m: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Candidate HDVs of each CAV: ahead (bumper-to-bumper gap along the CAV's heading in [0, ``max_gap_m``]), within
    ``max_lateral_m`` of its axis, the ≤ k smallest gaps first. Returns (idx (n, k) −1-padded, gap (n, k) inf-padded).
    Vehicles alongside (overlapping the CAV) are not candidates: they are nobody's leader yet.

    Only HDVs within |Δx| ≤ hypot(max_gap + longest half-lengths, max_lateral) can qualify (:func:`x_window`).
    """
    n, m = cav_xy.shape[0], hdv_xy.shape[0]
    if n == 0 or m == 0:
        return np.full((n, k), -1, np.int64), np.full((n, k), np.inf)
    reach = float(np.hypot(max_gap_m + 0.5 * (cav_len.max() + hdv_len.max()), max_lateral_m)) + 1e-6
    cols, inside = x_window(cav_xy[:, 0], hdv_xy[:, 0], reach)
    dx = hdv_xy[cols, 0] - cav_xy[:, 0, None]
    dy = hdv_xy[cols, 1] - cav_xy[:, 1, None]
    along = dx * cav_heading[:, 0, None] + dy * cav_heading[:, 1, None]
    lateral = dy * cav_heading[:, 0, None] - dx * cav_heading[:, 1, None]
    gap = along - 0.5 * (cav_len[:, None] + hdv_len[cols])
    ok = inside & (gap >= 0) & (gap <= max_gap_m) & (np.abs(lateral) <= max_lateral_m)
    return _smallest(np.where(ok, gap, np.inf), cols, k)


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
    idx, d2k = _smallest(key, cols, k)
    return idx, np.sqrt(d2k)


def lookup(values: np.ndarray, idx: np.ndarray, fill: int = -1) -> np.ndarray:
    """values[idx] where idx ≥ 0, else ``fill`` (safe for an empty ``values``)."""
    out = np.full(idx.shape, fill, dtype=values.dtype)
    ok = idx >= 0
    out[ok] = values[idx[ok]]
    return out
