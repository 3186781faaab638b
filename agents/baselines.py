"""Heuristic baselines (MODEL 12) on the same radio layer, seeds and traffic; only the decisions differ.

Every baseline drives its CAVs with the same long-term law (``isac_cosim.control``: constant-time-headway car
following on the CAV's own leader view, lane keeping) and differs in what it asks the network for:

* ``none``: no requests and no V2X; CAVs use their on-board sensor only (range 100 m, leader only).
* ``nearest``: sensing requests for the candidate HDVs with the smallest distance first; subscribes to the
  leader's broadcast when the leader is a CAV.
* ``voi``: requests the candidates whose short-term VoI reaches DL_th, highest VoI first; subscribes to the CAV
  broadcasts whose long-term VoI reaches DL_th (MODEL 8 ŝ_v).
* ``all``: requests every candidate HDV in coverage (within Δq_th) and subscribes to every candidate broadcast;
  what the RUs cannot carry is not delivered.

Budget rule (shared): request pairs are taken in the baseline's priority order while the RU-streams they need —
``radio.sense_rus`` per newly illuminated HDV and one per newly served CAV — fit into K·R/|cluster| streams of a
slot (a prefix of the priority order, computed with array ops). RU demand: a CAV asks for enough RUs to carry
its items at the rate its nearest RSU would give it alone (free-space SNR, MODEL 3–5), at most
``radio.comm_rus_max``; a requested HDV gets a sensing-only beam of ``radio.sense_rus`` RUs. Beams: angle-MRT
at the RSUs' predicted directions (``radio.beam`` selects another kind).
"""

from __future__ import annotations

import math

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control import cth_acceleration, lane_keeping_steer
from isac_cosim.decisions import Controls, LongTermView, RadioPlan, ShortTermView


class HeuristicPolicy:
    """Shared long-term control, budget rule and radio plan; subclasses choose requests and subscriptions."""

    name = "heuristic"
    uses_v2x = True
    static_requests = True
    """The priority depends only on the long-term slot's candidates, so the requests of short-term slot 0 are
    reused for slots 1 … T−1 (a policy whose priority changes within a long-term slot sets this False)."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self.rng = np.random.default_rng(0)
        self._cached: tuple[float, np.ndarray] | None = None

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self._cached = None

    # ------------------------------------------------------------------------------------ long term
    def long_term(self, view: LongTermView) -> Controls:
        cfg = self.config
        snap, rows = view.snapshot, view.cav_rows
        u = cth_acceleration(view.leader.gap_m, snap.speed_mps[rows], view.leader.speed_mps, view.leader.accel_mps2,
                             snap.allowed_speed_mps[rows], cfg.safety, cfg.traffic.dynamics)
        alpha = lane_keeping_steer(snap.lateral_offset_m[rows], view.heading_rel_rad, snap.speed_mps[rows],
                                   cfg.safety, cfg.traffic.dynamics)
        return Controls(u, alpha, self.subscribe(view))

    def subscribe(self, view: LongTermView) -> np.ndarray | None:
        """Default: the leader's broadcast when the leader is a CAV (column 0 holds it then)."""
        if not self.uses_v2x:
            return None
        snap, rows = view.snapshot, view.cav_rows
        bc = view.cav_broadcast_rows
        sub = np.zeros(bc.shape, bool)
        if bc.shape[1]:
            sub[:, 0] = (bc[:, 0] >= 0) & (bc[:, 0] == snap.leader_index[rows])
        return sub

    # ------------------------------------------------------------------------------------ short term
    def priority(self, view: ShortTermView) -> np.ndarray:
        """(n_cav, C) priority of each candidate request (higher first); −inf = never request."""
        return np.full(view.candidates.rows.shape, -np.inf)

    def requests(self, view: ShortTermView) -> np.ndarray:
        slot_start = view.snapshot.time_s
        if self.static_requests and self._cached is not None and self._cached[0] == slot_start:
            return self._cached[1]
        req = budgeted(self.priority(view), view)
        self._cached = (slot_start, req)
        return req

    def radio_plan(self, view: ShortTermView, requests: np.ndarray) -> RadioPlan:
        cfg = self.config.radio
        n_veh = view.snapshot.n_vehicles
        demand = np.zeros(n_veh, np.int64)
        weight = np.zeros(n_veh)
        n_items = view.pending_items + requests.sum(axis=1)
        cav = np.flatnonzero(n_items > 0)
        if cav.size:
            rows = view.cav_rows[cav]
            per_ru = items_per_ru(view, rows)
            demand[rows] = np.minimum(np.ceil(n_items[cav] / np.maximum(per_ru, 1)), cfg.comm_rus_max)
            weight[rows] = n_items[cav]
        rc, rk = np.nonzero(requests)
        if rc.size:
            targets = view.candidates.rows[rc, rk]
            demand[targets] = cfg.sense_rus
            np.add.at(weight, targets, 1.0)
        return RadioPlan(demand, weight, beam=cfg.beam)


def items_per_ru(view: ShortTermView, rows: np.ndarray) -> np.ndarray:
    """Items of ``radio.bsm_bytes`` one RU carries in a slot to each CAV at ``rows``, from the free-space SNR of
    its nearest RSU alone (MODEL 3–5: |α|²·M·P_r/K / σ²_RU; no interference, no joint-transmission gain)."""
    cfg = view.config.radio
    if view.clusters.shape[1] == 0:
        return np.zeros(rows.size)
    near = view.clusters[rows, 0]
    d = np.linalg.norm(view.veh_pos_m[rows] - view.rsu_pos_m[near], axis=1)
    snr = (cfg.wavelength_m / (4 * math.pi * d)) ** 2 * cfg.n_antennas * cfg.rsu_power_w / cfg.n_resource_units
    snr /= cfg.noise_ru_w
    bits = cfg.ru_bandwidth_hz * np.log2(1.0 + snr) * view.short_slot_s
    return np.floor(bits / (8 * cfg.bsm_bytes))


def budgeted(priority: np.ndarray, view: ShortTermView) -> np.ndarray:
    """Requests (n_cav, C) bool: the longest prefix of the pairs sorted by ``priority`` whose RU-streams fit.

    A pair costs ``radio.sense_rus`` streams if its HDV is not yet illuminated by an earlier pair and one stream
    if its CAV is not yet served; the slot offers K·R/|cluster| streams (MODEL 5 OFDMA rule).
    """
    cfg = view.config.radio
    valid = np.isfinite(priority) & (view.candidates.rows >= 0)
    pc, pk = np.nonzero(valid)
    out = np.zeros(priority.shape, bool)
    if pc.size == 0:
        return out
    order = np.argsort(-priority[pc, pk], kind="stable")
    pc, pk = pc[order], pk[order]
    hdv = view.candidates.rows[pc, pk]
    first_hdv = np.zeros(pc.size, bool)
    first_hdv[np.unique(hdv, return_index=True)[1]] = True
    first_cav = np.zeros(pc.size, bool)
    first_cav[np.unique(pc, return_index=True)[1]] = True
    cost = first_hdv * cfg.sense_rus + first_cav * 1
    n_rsu = view.rsu_pos_m.shape[0]
    capacity = cfg.n_resource_units * n_rsu // max(min(cfg.cluster_size, n_rsu), 1)
    take = np.cumsum(cost) <= capacity
    out[pc[take], pk[take]] = True
    return out


class NoSharing(HeuristicPolicy):
    """MODEL 12 ``none``: on-board sensing only; no requests, no V2X."""

    name = "none"
    uses_v2x = False


class Nearest(HeuristicPolicy):
    """MODEL 12 ``nearest``: the candidate with the smallest distance first."""

    name = "nearest"

    def priority(self, view: ShortTermView) -> np.ndarray:
        return np.where(view.candidates.rows >= 0, -view.candidates.distance_m, -np.inf)


class ValueOfInformation(HeuristicPolicy):
    """MODEL 8 heuristic ``voi``: request ŝ_v = {c : VoI(c→v) ≥ DL_th}, highest VoI first."""

    name = "voi"

    def priority(self, view: ShortTermView) -> np.ndarray:
        c = view.candidates
        return np.where(c.selected, np.nan_to_num(c.voi_bits, nan=-np.inf), -np.inf)

    def subscribe(self, view: LongTermView) -> np.ndarray | None:
        voi = np.nan_to_num(view.cav_broadcast_voi_bits, nan=-np.inf)
        return (view.cav_broadcast_rows >= 0) & (voi >= self.config.voi.threshold_bits)


class ShareAll(HeuristicPolicy):
    """MODEL 12 ``all``: sense every candidate HDV, share every candidate broadcast; what does not fit is lost."""

    name = "all"

    def priority(self, view: ShortTermView) -> np.ndarray:
        return np.where(view.candidates.rows >= 0, -view.candidates.distance_m, -np.inf)

    def requests(self, view: ShortTermView) -> np.ndarray:
        return view.candidates.rows >= 0

    def subscribe(self, view: LongTermView) -> np.ndarray | None:
        return view.cav_broadcast_rows >= 0


BASELINES: dict[str, type[HeuristicPolicy]] = {
    cls.name: cls for cls in (NoSharing, Nearest, ValueOfInformation, ShareAll)
}
