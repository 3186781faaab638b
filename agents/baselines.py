"""Heuristic baselines (MODEL 12) on the same radio layer, seeds and traffic; only the decisions differ.

Every baseline drives its CAVs with the same long-term law (``isac_cosim.control.controller``: constant-time-headway car
following on the CAV's own leader view, lane keeping) and differs in what it asks the network for:

* ``none``: no requests and no V2X; CAVs use their on-board sensor only (range 100 m, leader only).
* ``nearest``: a sensing request for the candidate HDV with the smallest gap; subscribes to the leader's
  broadcast when the leader is a CAV.
* ``voi``: requests the selected candidates (MODEL 8 ŝ_v), highest VoI first; ``voi.target`` chooses the VoI
  (``spacing``: the plug-in MI of the spacing error, the default; ``decision``: MODEL 8.1) and ``voi.selection``
  the rule (``threshold``: VoI ≥ DL_th, the default; ``fill``: descending VoI until the request budget is used);
  subscribes to the CAV broadcasts whose long-term VoI reaches DL_th.
* ``voi_decision``: ``voi`` with the decision target and ``fill`` (MODEL 8.1, 12).
* ``all``: requests every candidate HDV in coverage (within Δq_th) and subscribes to every candidate broadcast;
  what the RUs cannot carry is not delivered.
* ``random``: random (CAV, HDV) pairs up to the RU budget.
* ``aoi``: the pairs whose information is oldest first.
* ``ttc``: the pairs with the smallest closing TTC first (ties: gap).
* ``genie``: perfect states of every vehicle at every CAV (an upper bound); no radio traffic.
* ``liu_lite``, ``dou_lite``: the literature benchmarks of the seed paper, reduced as MODEL 12 says (see their
  classes).

Requests (MODEL 8, :meth:`HeuristicPolicy.requests`): each ordering's priority, masked by the refresh rule (a
candidate refreshed earlier in the long-term slot is not asked for again: SUMO does not step within it, MODEL 1, so
the report would repeat itself; masked before the pick, so it yields to the next candidate), then the pick under
the request budget ``control.request_budget`` (items per CAV per short-term slot, one cap for every ordering;
``auto``: each ordering's own rule). Under MODEL 12's "equal split" every CAV asks for its own highest-priority
candidate and the round-robin scheduler shares the RUs out across CAVs and slots (a request whose HDV is not sensed
in the slot carries the network's latest track, if fresh); ``ttc`` (and ``voi.selection: fill``) instead takes the
highest pairs across all CAVs until the slot's RU-streams are spent (``planning.budgeted``). RU demand
(``planning.default_radio_plan``): a CAV asks for the RUs its items need, a requested HDV gets a sensing-only beam of
``radio.sense_rus`` RUs. Beams: angle-MRT at the RSUs' predicted directions (``radio.beam`` selects another kind).
Candidates are the HDVs ahead within Δq_th in the CAV's and the neighbouring lanes, smallest gap first
(``sim.types.Candidates``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control.controller import heuristic_controls, heuristic_terms
from isac_cosim.control.decision_voi import decision_voi_bits
from isac_cosim.control.planning import (
    budgeted,
    default_radio_plan,
    items_per_ru,
    leader_subscription,
    not_refreshed,
    request_cap,
    top_per_cav,
)
from isac_cosim.env.requests import concat_known, truth_knowledge
from isac_cosim.radio.mi_schedule import dou_schedule, rus_needed_for_mi
from isac_cosim.radio.sensing import echo_beta2, echo_snr_tot
from isac_cosim.sim.perception import relative_to
from isac_cosim.sim.types import Controls, LongTermView, RadioPlan, ShortTermView


class HeuristicPolicy:
    """Shared long-term control, request rule and radio plan; subclasses choose the priority of each candidate and
    the subscriptions.

    Requests of short-term slot t (:meth:`requests`): the priority (:meth:`ranking`), masked by the refresh rule of
    MODEL 8 (``planning.not_refreshed``), then the pick (:meth:`pick`) under the request budget
    (``control.request_budget``). The mask comes before the pick, so a candidate refreshed earlier in the long-term
    slot yields to the next one."""

    name = "heuristic"
    uses_v2x = True
    reads_truth = False
    """True only for the upper bounds that are handed the ground truth (``genie``, ``genie_leader``, MODEL 12); every
    other baseline is held to the no-ground-truth test (``tests/sim/test_no_ground_truth.py``)."""
    split = "equal"
    """How the priority becomes requests: ``equal`` (MODEL 12 "equal split": every CAV asks for its own top
    candidate, and the round-robin RU scheduler shares the RUs out across CAVs and slots) or ``budget`` (the
    pairs with the highest priority across all CAVs until the slot's RU-streams are spent). With an integer
    ``control.request_budget`` b, ``equal`` asks for each CAV's b highest and ``budget`` caps each CAV at b."""
    static_requests = True
    """The priority depends only on the long-term slot's candidates, so it is computed in short-term slot 0 and
    reused for slots 1 … T−1 (the pick is redone every slot, after the refresh mask); a policy whose priority
    changes within a long-term slot sets this False."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self.request_cap = request_cap(config)
        """``control.request_budget``: items per CAV per short-term slot, None = ``auto``."""
        self.rng = np.random.default_rng(0)
        self._cached: tuple[float, np.ndarray] | None = None

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self._cached = None

    # ------------------------------------------------------------------------------------ long term
    def long_term(self, view: LongTermView) -> Controls:
        u, alpha, emergency = heuristic_controls(self.knowledge(view), self.config)
        return Controls(u, alpha, self.subscribe(view), emergency)

    def knowledge(self, view: LongTermView) -> LongTermView:
        """The view the controller acts on: the CAVs' own knowledge (the upper-bound baselines substitute the
        truth)."""
        return view

    def subscribe(self, view: LongTermView) -> np.ndarray | None:
        """Default: the leader's broadcast when the leader is a CAV (``planning.leader_subscription``)."""
        return leader_subscription(view) if self.uses_v2x else None

    # ------------------------------------------------------------------------------------ short term
    def priority(self, view: ShortTermView) -> np.ndarray:
        """(n_cav, C) priority of each candidate request (higher first); −inf = never request."""
        return np.full(view.candidates.rows.shape, -np.inf)

    def ranking(self, view: ShortTermView) -> np.ndarray:
        """(n_cav, C) :meth:`priority`, computed once per long-term slot when ``static_requests``."""
        slot_start = view.snapshot.time_s
        if self.static_requests and self._cached is not None and self._cached[0] == slot_start:
            return self._cached[1]
        priority = self.priority(view)
        self._cached = (slot_start, priority)
        return priority

    def requests(self, view: ShortTermView) -> np.ndarray:
        """β (n_cav, C) bool: the pick among the candidates not refreshed in this long-term slot (class docstring)."""
        priority = self.ranking(view)
        if view.slot_index > 0:
            priority = np.where(not_refreshed(view), priority, -np.inf)
        return self.pick(priority, view)

    def pick(self, priority: np.ndarray, view: ShortTermView) -> np.ndarray:
        """The requests (n_cav, C) bool from masked priorities (−inf = never), under the request budget."""
        if self.split == "budget":
            return budgeted(priority, view, self.request_cap)
        return top_per_cav(priority, 1 if self.request_cap is None else self.request_cap)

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
    """MODEL 8 heuristic ``voi``: request ŝ_v, highest VoI first. Broadcasts: VoI ≥ DL_th; the nearest CAV ahead in
    the lane also while its VoI is not yet estimated.

    * ``voi.target``: ``spacing`` (default, the paper's) ranks by the plug-in MI of the CAV's future spacing error
      (``Candidates.voi_bits``); ``decision`` by the decision VoI of MODEL 8.1 (``control/decision_voi.py``),
      computed once per long-term slot in :meth:`long_term` from the CAV's knowledge and the network's tracks.
    * ``voi.selection``: ``threshold`` (default) takes ŝ_v = {c : VoI ≥ DL_th}, each CAV its highest per short-term
      slot (equal split); ``fill`` takes the candidates in descending VoI, DL_th as a floor, until the slot's
      RU-streams are spent across all CAVs (``planning.budgeted``). With an integer ``control.request_budget`` b both
      take each CAV's b highest.
    * Candidates without a VoI yet are ranked by the fallback rule, smallest estimated TTC first (then smallest gap),
      so that a new candidate (a cut-in) is never ignored for want of data (MODEL 8). Spacing target: those without
      enough samples, ahead of the scored ones (the fallback is transient: a pair keeps its last estimate). Decision
      target: those neither the network nor the CAV tracks (the network cannot say what a report would change before
      it has sensed the vehicle), after the ones whose VoI reaches DL_th (a stale track recurs, so acquisition must
      not crowd out value)."""

    name = "voi"
    FALLBACK_TIER = 1e6
    """Fallback priorities sit this far from any VoI (which is bounded by a few tens of bits)."""

    def __init__(self, config: Config) -> None:
        super().__init__(config)
        self._decision: tuple[float, np.ndarray] | None = None
        """(slot start τ, (n_cav, C) decision VoI [bit], NaN for the candidates neither the network nor the CAV has
        tracked) of the current long-term slot (``voi.target: decision``)."""

    def reset(self, seed: int) -> None:
        super().reset(seed)
        self._decision = None

    @property
    def split(self) -> str:  # type: ignore[override]
        """``fill`` under ``auto`` spends the slot's RU-streams (``budget``); otherwise each CAV's own top (``equal``:
        one, or the b of ``control.request_budget``)."""
        return "budget" if self.config.voi.selection == "fill" and self.request_cap is None else "equal"

    @property
    def spacing_voi(self) -> bool:
        """The co-simulation estimates the spacing VoI only for the spacing target (``sim.types.needs_spacing_voi``)."""
        return self.config.voi.target == "spacing"

    def long_term(self, view: LongTermView) -> Controls:
        if self.config.voi.target != "decision":
            return super().long_term(view)
        u, alpha, emergency, relevance = heuristic_terms(view, self.config)  # u⁰, e⁰ of MODEL 8.1 too
        c = view.candidates  # the short-term views of the slot share them
        scored = decision_voi_bits(view, self.config, (u, emergency, relevance))
        bits = np.where(c.tracked | np.isfinite(c.age_s), scored, np.nan)
        self._decision = (view.snapshot.time_s, bits)
        return Controls(u, alpha, self.subscribe(view), emergency, bits)

    def voi_bits(self, view: ShortTermView) -> np.ndarray:
        """(n_cav, C) the VoI of ``voi.target`` [bit] (NaN: none yet)."""
        if self.config.voi.target == "spacing":
            return view.candidates.voi_bits
        if self._decision is None or self._decision[0] != view.snapshot.time_s:
            raise RuntimeError(f"policy {self.name}: long_term() must run before requests() in each long-term slot "
                               "(the decision VoI is computed there)")
        return self._decision[1]

    def priority(self, view: ShortTermView) -> np.ndarray:
        c = view.candidates
        bits = self.voi_bits(view)
        unscored = (c.rows >= 0) & np.isnan(bits)
        fallback = np.where(np.isfinite(c.ttc_s), c.ttc_s, 1e4 + np.clip(c.distance_m, 0.0, 1e4))
        scored = np.nan_to_num(bits, nan=-np.inf)
        chosen = (c.rows >= 0) & (scored >= self.config.voi.threshold_bits)
        if self.config.voi.target == "spacing":
            chosen &= c.selected
            tier = 2 * self.FALLBACK_TIER - fallback
        else:
            tier = -self.FALLBACK_TIER - fallback
        return np.where(unscored, tier, np.where(chosen, scored, -np.inf))

    def subscribe(self, view: LongTermView) -> np.ndarray | None:
        bits = view.cav_broadcast_voi_bits
        sub = (view.cav_broadcast_rows >= 0) & (np.nan_to_num(bits, nan=-np.inf) >= self.config.voi.threshold_bits)
        return sub | (leader_subscription(view) & np.isnan(bits))


class DecisionValue(ValueOfInformation):
    """MODEL 12 ``voi_decision``: the decision VoI of MODEL 8.1, highest first, filling the request budget (``voi``
    with ``voi.target: decision`` and ``voi.selection: fill``, whatever the configuration says of those two keys);
    DL_th a floor, the fallback rule for candidates nobody tracks yet, broadcasts as ``voi``."""

    name = "voi_decision"

    def __init__(self, config: Config) -> None:
        super().__init__(replace(config, voi=replace(config.voi, target="decision", selection="fill")))


class ShareAll(HeuristicPolicy):
    """MODEL 12 ``all``: sense every candidate HDV, share every candidate broadcast; what does not fit is lost. With
    an integer ``control.request_budget`` b, each CAV's b nearest (not yet refreshed in the long-term slot)."""

    name = "all"

    def priority(self, view: ShortTermView) -> np.ndarray:
        return np.where(view.candidates.rows >= 0, -view.candidates.distance_m, -np.inf)

    def pick(self, priority: np.ndarray, view: ShortTermView) -> np.ndarray:
        if self.request_cap is None:
            return np.isfinite(priority) & (view.candidates.rows >= 0)
        return top_per_cav(priority, self.request_cap)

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
    split = "budget"

    def priority(self, view: ShortTermView) -> np.ndarray:
        c = view.candidates
        valid = c.rows >= 0
        key_ttc = np.where(np.isfinite(c.ttc_s), c.ttc_s, 1e9)
        order = np.lexsort((c.distance_m.ravel(), key_ttc.ravel()))
        rank = np.empty(order.size)
        rank[order] = np.arange(order.size)
        return np.where(valid, -rank.reshape(c.rows.shape), -np.inf)


class Genie(HeuristicPolicy):
    """MODEL 12 ``genie``: the true state of every vehicle within Δq_th at every CAV, fed to the same controller
    (MODEL 7.4); no requests, no V2X. The upper bound of what information can buy this controller."""

    name = "genie"
    uses_v2x = False
    reads_truth = True

    def knowledge(self, view: LongTermView) -> LongTermView:
        known = truth_knowledge(view, self.config.perception.share_range_m)
        return replace(view, known=known, relative=relative_to(known, view.observers))


class GenieLeader(HeuristicPolicy):
    """MODEL 12 ``genie_leader``: the true state of the in-lane predecessor only (SUMO's leader); everything else as
    the CAV's on-board sensors see it. Separates knowing the leader from anticipating the others."""

    name = "genie_leader"
    uses_v2x = False
    reads_truth = True

    def knowledge(self, view: LongTermView) -> LongTermView:
        snap, rows = view.snapshot, view.cav_rows
        lead = snap.leader_index[rows]
        has = np.flatnonzero(lead >= 0)
        truth = truth_knowledge(view, np.inf, pairs=(has, lead[has]))
        own = view.known
        lead_index = np.full(rows.size, -1, np.int64)
        lead_index[has] = view.vehicle_index[lead[has]]
        others = own.take(np.flatnonzero(own.target_index != lead_index[own.cav]))
        known = concat_known(others, truth)
        return replace(view, known=known, relative=relative_to(known, view.observers))


class LiuLite(HeuristicPolicy):
    """MODEL 12 ``liu_lite`` (after Z. Liu et al. 2023, STAR-RIS-empowered ISAC, sensing-SNR maximisation).

    The V2I road has no RIS, so this is the RIS-free reduction: per RSU and RU, x = √p_c w_c ζ_c + √p_s w_s s with
    angle-MRT beams toward the communication user c and the sensing target t, and the split that maximises the
    illumination p_c g_tc + p_s g_ts subject to SINR_c ≥ Γ,

        p_s* = (P − Γ(I + σ²)/(|α_c|² g_cc)) / (1 + Γ g_cs/g_cc),   p_c = P − p_s*   (comm only when p_s* < 0),

    Γ being the SINR the user's items need on its RUs (``radio/overlay.py::liu_power_split``). Targets in round
    robin (the candidates whose information is oldest, one per CAV and slot, sensed by the overlays, not by RUs of
    their own); sensing metric SNR; no CRB and no Doppler (track speeds by differencing positions); no VoI or TTC.
    """

    name = "liu_lite"
    static_requests = False

    def priority(self, view: ShortTermView) -> np.ndarray:
        c = view.candidates
        return np.where(c.rows >= 0, np.minimum(view.candidate_age_s, 1e6), -np.inf)

    def radio_plan(self, view: ShortTermView, requests: np.ndarray) -> RadioPlan:
        n_items = view.pending_items + requests.sum(axis=1)
        plan = default_radio_plan(view, np.zeros_like(requests))
        demand = plan.demand_ru.copy()
        cav = np.flatnonzero(n_items > 0)
        if cav.size:
            per_ru = items_per_ru(view, view.cav_rows[cav])
            demand[view.cav_rows[cav]] = np.minimum(np.ceil(n_items[cav] / np.maximum(per_ru, 1)),
                                                    self.config.radio.comm_rus_max)
        items = np.zeros(view.snapshot.n_vehicles)
        items[view.cav_rows] = n_items
        targets = np.unique(view.candidates.rows[requests])
        return RadioPlan(demand, np.maximum(plan.weight, items), beam="angle_mrt", items=items, mode="liu",
                         overlay_targets=targets, doppler=False)


class DouLite(HeuristicPolicy):
    """MODEL 12 ``dou_lite`` (after Dou et al. 2023, sensing-efficient NOMA-aided ISAC; reconstructed from its
    abstract).

    1. NOMA pairing: CAVs inside one beam (|u₁ − u₂| < 1/M) and one cluster share one beam and their RUs; the far
       user's share a_f ≥ ½ is the minimum that meets its rate, the near user cancels it (SIC):
       SINR_f = a_f p g_f / ((1 − a_f) p g_f + I_f + σ²), SINR_n = (1 − a_f) p g_n / (I_n + σ²).
    2. Sensing mutual information of target t over its G_t resource elements: I_t = G_t log₂(1 + SNR_tot/G_t);
       a target counts as sensed if I_t ≥ I_req (:data:`I_REQ_BITS`).
    3. Schedule: c_t, the RUs target t needs for I_t ≥ I_req (from its predicted one-RU echo SNR, MODEL 6, at its
       nearest RSU); sort ascending and add targets while the RU budget left after the users' minimum needs
       allows (this maximises the count). Every CAV that has a scheduled target as candidate requests its report.
    4. No Doppler (angle and range only; speeds by differencing tracks). No VoI or TTC.
    """

    name = "dou_lite"
    static_requests = True
    I_REQ_BITS = 120.0
    """I_req: about the MI of one RU at the 20 dB detection threshold (G = 224, SNR 100: 224·log₂(1.45) ≈ 119 bit)."""

    def priority(self, view: ShortTermView) -> np.ndarray:
        """1 for every (CAV, candidate) pair whose HDV is scheduled (step 3), −inf otherwise."""
        cfg = self.config.radio
        c = view.candidates
        targets = np.unique(c.rows[c.rows >= 0])
        out = np.zeros(c.rows.shape, bool)
        if targets.size:
            snr1 = one_ru_echo_snr(view, targets)
            cost = rus_needed_for_mi(snr1, self.I_REQ_BITS, cfg.n_resource_units, cfg.tones_per_ru * cfg.n_symbols)
            n_rsu = view.rsu_pos_m.shape[0]
            users = int(np.count_nonzero(view.pending_items > 0))
            budget = max(cfg.n_resource_units * n_rsu // max(min(cfg.cluster_size, n_rsu), 1) - users, 0)
            chosen = targets[dou_schedule(cost, budget)]
            out = np.isin(c.rows, chosen) & (c.rows >= 0)
            self._cost = dict(zip(targets.tolist(), cost.tolist()))
        return np.where(out, 1.0, -np.inf)

    def pick(self, priority: np.ndarray, view: ShortTermView) -> np.ndarray:
        """Every scheduled pair (each CAV's nearest b of them with an integer ``control.request_budget``)."""
        if self.request_cap is None:
            return np.isfinite(priority)
        return top_per_cav(priority, self.request_cap)

    def radio_plan(self, view: ShortTermView, requests: np.ndarray) -> RadioPlan:
        plan = default_radio_plan(view, requests)
        rc, rk = np.nonzero(requests)
        if rc.size:
            targets = view.candidates.rows[rc, rk]
            cost = np.array([self._cost.get(t, self.config.radio.sense_rus) for t in targets.tolist()])
            plan.demand_ru[targets] = np.maximum(cost, 1)
        return RadioPlan(plan.demand_ru, plan.weight, beam="angle_mrt", items=plan.items, mode="dou", doppler=False)


def one_ru_echo_snr(view: ShortTermView, rows: np.ndarray) -> np.ndarray:
    """Predicted SNR_tot (n,) of one RU of an angle-MRT beam at full per-RU power toward each vehicle at ``rows``
    from its nearest RSU (MODEL 6: M_r·N_s·|β|²·(P_r/K)·M / σ²_tone at the predicted distance)."""
    cfg = view.config.radio
    near = view.clusters[rows, 0]
    d = np.linalg.norm(view.veh_pos_m[rows] - view.rsu_pos_m[near], axis=1)
    gain = cfg.rsu_power_w / cfg.n_resource_units * cfg.n_antennas
    return echo_snr_tot(echo_beta2(d, cfg.wavelength_m, cfg.rcs_m2), gain, cfg)


BASELINES: dict[str, type[HeuristicPolicy]] = {
    cls.name: cls for cls in (NoSharing, Nearest, ValueOfInformation, ShareAll, RandomPairs, AgeOfInformation,
                              GreedyTTC, DecisionValue, Genie, GenieLeader, LiuLite, DouLite)
}
