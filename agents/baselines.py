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
* ``random``: random (CAV, HDV) pairs up to the RU budget.
* ``aoi``: the pairs whose information is oldest first.
* ``ttc``: the pairs with the smallest closing TTC first (ties: gap).
* ``genie``: perfect states of every vehicle at every CAV (an upper bound); no radio traffic.

Budget rule and RU demand (shared, ``isac_cosim/planning.py``): request pairs are taken in the baseline's
priority order while the RU-streams they need fit into the slot; a CAV asks for the RUs its items need, a
requested HDV gets a sensing-only beam of ``radio.sense_rus`` RUs. Beams: angle-MRT at the RSUs' predicted
directions (``radio.beam`` selects another kind).
"""

from __future__ import annotations

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control import cth_acceleration, lane_keeping_steer
from isac_cosim.decisions import Controls, LongTermView, RadioPlan, ShortTermView
from isac_cosim.planning import budgeted, default_radio_plan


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
        return default_radio_plan(view, requests)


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


class RandomPairs(HeuristicPolicy):
    """MODEL 12 ``random``: random (CAV, HDV) pairs up to the RU budget (seeded, redrawn every short-term slot)."""

    name = "random"
    static_requests = False

    def priority(self, view: ShortTermView) -> np.ndarray:
        p = self.rng.random(view.candidates.rows.shape)
        return np.where(view.candidates.rows >= 0, p, -np.inf)


class AgeOfInformation(HeuristicPolicy):
    """MODEL 12 ``aoi``: the largest age since the last delivered update first (never delivered = oldest).

    The ages are those of the current short-term slot, so a pair served in slot t drops back in slot t + 1."""

    name = "aoi"
    static_requests = False

    def priority(self, view: ShortTermView) -> np.ndarray:
        age = np.minimum(view.candidate_age_s, 1e6)
        return np.where(view.candidates.rows >= 0, age, -np.inf)


class GreedyTTC(HeuristicPolicy):
    """MODEL 12 ``ttc``: the smallest closing TTC first (ties and non-closing pairs: by gap), RUs to the most
    critical pairs until the budget is spent. TTCs are the CAV's estimate from its own speed and the candidate's
    announced distance and speed."""

    name = "ttc"

    def priority(self, view: ShortTermView) -> np.ndarray:
        c = view.candidates
        valid = c.rows >= 0
        key_ttc = np.where(np.isfinite(c.ttc_s), c.ttc_s, 1e9)
        order = np.lexsort((c.distance_m.ravel(), key_ttc.ravel()))
        rank = np.empty(order.size)
        rank[order] = np.arange(order.size)
        return np.where(valid, -rank.reshape(c.rows.shape), -np.inf)


class Genie(HeuristicPolicy):
    """MODEL 12 ``genie``: perfect HDV (and CAV) states at every CAV — the leader's true gap, speed and acceleration
    feed the same CTH law; no requests are needed. An upper bound on what information can buy."""

    name = "genie"
    uses_v2x = False

    def long_term(self, view: LongTermView) -> Controls:
        cfg = self.config
        snap, rows = view.snapshot, view.cav_rows
        lead = snap.leader_index[rows]
        has = lead >= 0
        lr = np.maximum(lead, 0)
        gap = np.where(has, snap.gap_m[rows], np.nan)
        u = cth_acceleration(gap, snap.speed_mps[rows], np.where(has, snap.speed_mps[lr], np.nan),
                             np.where(has, snap.accel_mps2[lr], np.nan), snap.allowed_speed_mps[rows], cfg.safety,
                             cfg.traffic.dynamics)
        alpha = lane_keeping_steer(snap.lateral_offset_m[rows], view.heading_rel_rad, snap.speed_mps[rows],
                                   cfg.safety, cfg.traffic.dynamics)
        return Controls(u, alpha, None)


BASELINES: dict[str, type[HeuristicPolicy]] = {
    cls.name: cls for cls in (NoSharing, Nearest, ValueOfInformation, ShareAll, RandomPairs, AgeOfInformation,
                              GreedyTTC, Genie)
}
