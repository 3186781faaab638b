"""The request learner's side of the RL environment (MODEL 14.4): its action, a residual on a base priority, and its
reward, the decision improvement at the next decision.

Action (``agents.request_learner`` ≠ ``none``). One vector a_v ∈ [−1, 1]^C per CAV per long-term slot τ (C =
``agents.n_candidates``, one entry per candidate column of ``Candidates``), used in the T short-term slots of τ:

    priority_v,c = base_v,c + s·a_v,c   (base finite; −inf stays −inf),

base the priority of the heuristic ``agents.request_base`` (``voi_decision``: the decision VoI of MODEL 8.1 with its
fallback tiers; ``ttc``: minus the rank of the closing TTC), s its scale (:func:`residual_scale`), then the base's
refresh rule (MODEL 8: a candidate refreshed earlier in the long-term slot is masked before the pick) and its pick under
the request budget (``control.request_budget``). A residual below −:data:`WITHHOLD` withholds the candidate
(−inf): within a long-term slot the refresh rule lets a CAV ask for up to T·b distinct candidates, so where that
covers its candidate set (tiny: C = 8, T = 10, b = 1) an ordering alone would change only when, not what, it is
told. a = 0 gives the base's requests exactly (:func:`learned_requests` skips the addition then); the residual
reorders within the base's candidates and tiers and may withhold them, it neither revives a −inf (never requested)
candidate nor crosses a fallback tier.

Reward (training signal; the one place besides ``env/rewards.py`` and ``safety.py`` where the truth is read, never
an input of a decision). For CAV v after SUMO executed slot τ, at τ + 1:

    r_v = ρ_v·(|u(k⁻) − u*| − |u(k⁺) − u*|) + (z_max − z_emerg)·(1[e(k⁻) ≠ e*] − 1[e(k⁺) ≠ e*]),
    ρ_v = 1 + 4·1[Ξ_true < 2Ξ_th],

u, e the command and emergency flag of the controller of MODEL 7.4 (``controller.heuristic_controls``, evaluated
for the CAVs that received a report only, :func:`controls_on`), k⁺ the CAV's
knowledge at τ + 1 (what it has, the reports delivered in slot τ included), k⁻ the same knowledge without the ISAC
reports delivered in slot τ, u*, e* the controller on the truth (the ``genie`` knowledge, :func:`truth_knowledge`),
Ξ_true the true TTC to the true predecessor and Ξ_th its risk threshold (MODEL 7.5).

k⁻ is the exact counterfactual, not a leave-one-out: :class:`DeliveryLog` keeps, for every (CAV, HDV) pair that was
requested in slot τ, the CAV's track of it as it stood before its first delivery of the slot (within a long-term slot
only ISAC reports update a CAV's tracks of HDVs: the on-board sensors measure at the slot's start, broadcasts come
from CAVs), and at τ + 1 replays on those tracks alone what the perception did to the real ones (the timeout, then
the on-board measurements of τ + 1, the same draws: ``Perception.last_onboard``), with the public ``Knowledge`` API.
So k⁻ differs from k⁺ only in the delivered pairs, and r_v = 0 exactly for a CAV that received no report. (What a
request changes besides the knowledge, the radio's beams and the bundle's size, is not part of k⁻: the reward is the
decision value of what was delivered.) Cost per long-term slot: three controller calls (k⁺, k⁻, truth) and the replay
of the delivered pairs.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from isac_cosim import safety
from isac_cosim.config import Config
from isac_cosim.control.controller import anticipative_terms, may_enter, signal_inputs
from isac_cosim.control.decision_voi import decision_voi_bound_bits
from isac_cosim.control.planning import not_refreshed
from isac_cosim.growable import PairIndex
from isac_cosim.sim.neighbours import nearest
from isac_cosim.sim.perception import relative_to, tracking
from isac_cosim.sim.perception.knowledge import KNOWLEDGE_COLUMNS, Knowledge
from isac_cosim.sim.types import SOURCE_ONBOARD, KnownVehicles, LongTermView, Observers, Relative, ShortTermView

REQUEST_BASES = ("voi_decision", "ttc")
"""The base priorities of ``agents.request_base``."""
WITHHOLD = 0.5
"""A candidate whose residual is below −this is not requested in the long-term slot."""
RISK_WEIGHT = 4.0
"""ρ_v = 1 + this where the true TTC is below twice the risk threshold (MODEL 14.4)."""


# ---------------------------------------------------------------------------------------------- action
def residual_scale(config: Config) -> float:
    """s, the priority a residual of 1 adds: ``voi_decision``, the decision VoI's bound (MODEL 8.1, ≈ 7.5 bit: a = 1
    lifts a candidate worth nothing above any scored one); ``ttc``, C ranks (``agents.n_candidates``)."""
    if config.agents.request_base == "voi_decision":
        return decision_voi_bound_bits(config)
    return float(config.agents.n_candidates)


def learned_requests(base, view: ShortTermView, residual: np.ndarray, scale: float) -> np.ndarray:
    """β (n_cav, C) bool of short-term slot ``view``: ``base``'s priority (``HeuristicPolicy.ranking``) plus
    ``scale``·``residual`` (n_cav, C) where finite, −inf where the residual is below −:data:`WITHHOLD`, the refresh
    mask (``planning.not_refreshed``), then ``base``'s pick under the request budget (``HeuristicPolicy.pick``). A zero
    residual is ``base.requests(view)`` exactly."""
    priority = base.ranking(view)
    if np.any(residual):
        priority = np.where(np.isfinite(priority) & (residual >= -WITHHOLD), priority + scale * residual, -np.inf)
    if view.slot_index > 0:
        priority = np.where(not_refreshed(view), priority, -np.inf)
    return base.pick(priority, view)


# ---------------------------------------------------------------------------------------------- truth
def truth_knowledge(view: LongTermView, radius_m: float,
                    pairs: tuple[np.ndarray, np.ndarray] | None = None, cavs: np.ndarray | None = None
                    ) -> KnownVehicles:
    """Exact tracks (zero covariance) from SUMO's truth: every vehicle within ``radius_m`` of each CAV (of the CAV
    positions ``cavs`` only, sorted, where given), or the given (CAV position, snapshot row) ``pairs``. For the
    upper-bound baselines (MODEL 12) and the request reward only."""
    snap, rows = view.snapshot, view.cav_rows
    if pairs is None:
        which = np.arange(rows.size) if cavs is None else np.asarray(cavs, np.int64)
        idx, _ = nearest(snap.pos_m[rows[which], :2], snap.pos_m[:, :2], snap.n_vehicles, radius_m)
        idx = np.where(idx == rows[which][:, None], -1, idx)
        at, col = np.nonzero(idx >= 0)
        cav, target = which[at], idx[at, col]
    else:
        cav, target = pairs
    order = np.lexsort((target, cav))
    cav, target = cav[order], target[order]
    h = np.stack([np.cos(snap.heading_rad[target]), np.sin(snap.heading_rad[target])], axis=1)
    x = np.concatenate([snap.pos_m[target, :2], snap.velocity_mps[target, :2], snap.accel_mps2[target, None] * h],
                       axis=1)
    n = cav.size
    return KnownVehicles(cav, view.vehicle_index[target], x, np.zeros((n, 6, 6)), snap.length_m[target],
                         snap.width_m[target], np.zeros(n, np.int8), np.zeros(n))


def concat_known(a: KnownVehicles, b: KnownVehicles) -> KnownVehicles:
    """Two sets of tracks as one, sorted by (CAV, target)."""
    fields = [np.concatenate([getattr(a, f), getattr(b, f)]) for f in
              ("cav", "target_index", "x", "p", "length_m", "width_m", "source", "age_s")]
    order = np.lexsort((fields[1], fields[0]))
    return KnownVehicles(*[f[order] for f in fields])


# ---------------------------------------------------------------------------------------------- counterfactual
class DeliveryLog:
    """The (CAV, HDV) pairs delivered an ISAC report in one long-term slot, with each CAV's track of them as it stood
    before (module docstring). Keys are ``PairIndex.key(CAV index, target index)`` of stable vehicle indices."""

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        """A new long-term slot."""
        self.saved: dict[str, np.ndarray] = {"key": np.zeros(0, np.int64),
                                             **{name: np.zeros((0, *col.shape), col.dtype)
                                                for name, col in KNOWLEDGE_COLUMNS.items()}}
        """Pre-delivery rows of the pairs requested so far (``key`` (n,) and the ``Knowledge`` columns); a pair the CAV
        did not track has no row."""
        self.requested = np.zeros(0, np.int64)
        """Keys of every pair requested so far in the slot (sorted, unique)."""
        self.delivered = np.zeros(0, np.int64)
        """Keys of the pairs whose report was delivered and fused (sorted, unique)."""

    def before(self, knowledge: Knowledge, keys: np.ndarray) -> None:
        """Short-term slot about to run with requests ``keys`` (n,): keep the CAVs' current rows of the pairs not
        requested before in this long-term slot (only reports change them within the slot)."""
        new = np.setdiff1d(keys, self.requested)
        if new.size == 0:
            return
        self.requested = np.union1d(self.requested, new)
        rows = knowledge.pairs.find(new)
        have = rows >= 0
        if have.any():
            r = rows[have]
            self.saved["key"] = np.concatenate([self.saved["key"], new[have]])
            for name in KNOWLEDGE_COLUMNS:
                self.saved[name] = np.concatenate([self.saved[name], getattr(knowledge, name)[r]])

    def after(self, keys: np.ndarray, fused: np.ndarray) -> None:
        """The slot ran: ``fused`` (n,) bool marks the requested ``keys`` whose report was delivered and carried a
        fresh network track (``Perception.receive_reports``)."""
        if np.any(fused):
            self.delivered = np.union1d(self.delivered, keys[fused])

    def counterfactual(self, template: Knowledge, onboard, cav_index: np.ndarray, target_rows_index: np.ndarray,
                       snap_length_m: np.ndarray, snap_width_m: np.ndarray, time_s: float
                       ) -> tuple[np.ndarray, KnownVehicles]:
        """k⁻'s tracks of the delivered pairs at the next slot's start ``time_s``: the pre-delivery rows, the
        timeout applied and the on-board measurements of that slot (``onboard``: ``Perception.last_onboard``, its
        ``cav`` positions in ``cav_index`` (n_cav,), its ``target`` snapshot rows, mapped to stable indices by
        ``target_rows_index``) fused, exactly as ``Perception.observe`` did to the real tracks. Returns the delivered
        keys and their tracks as ``KnownVehicles`` (``cav`` = position in ``cav_index``), sorted by (CAV, target)."""
        keys = self.delivered
        shadow = Knowledge(template.jerk_psd, template.timeout_s, capacity=max(keys.size, 1),
                           road_map=template.road_map, lateral_psd=template.lateral_psd)
        if keys.size == 0:
            return keys, KnownVehicles.empty()
        had = np.isin(self.saved["key"], keys)
        if had.any():
            rows, used = shadow.pairs.ensure(self.saved["key"][had])
            shadow.ensure(used - 1)
            for name in KNOWLEDGE_COLUMNS:
                getattr(shadow, name)[rows] = self.saved[name][had]
        shadow.drop_stale(time_s)
        if onboard is not None and onboard.cav.size:
            m_keys = PairIndex.key(cav_index[onboard.cav], target_rows_index[onboard.target])
            sel = np.flatnonzero(np.isin(m_keys, keys))
            if sel.size:
                t = onboard.target[sel]
                shadow.fuse(cav_index[onboard.cav[sel]], target_rows_index[t], time_s, onboard.z[sel],
                            tracking.H_POSITION_VELOCITY, onboard.covariance[sel], SOURCE_ONBOARD, snap_length_m[t],
                            snap_width_m[t])
        return keys, shadow.view(cav_index, time_s)


def without_delivered(known: KnownVehicles, cav_index: np.ndarray, keys: np.ndarray,
                      replacement: KnownVehicles) -> KnownVehicles:
    """k⁻: ``known`` (k⁺, ``cav`` = position in ``cav_index``) with the tracks of the pairs ``keys`` replaced by
    ``replacement`` (their counterfactual tracks; a pair absent there is absent from k⁻)."""
    own = np.isin(PairIndex.key(cav_index[known.cav], known.target_index), keys)
    if not own.any() and replacement.size == 0:
        return known
    return concat_known(known.take(~own), replacement)


def items_per_cav(keys: np.ndarray, cav_index: np.ndarray) -> np.ndarray:
    """(n_cav,) how many of the pair ``keys`` belong to each CAV of ``cav_index`` (stable indices)."""
    owner = np.asarray(keys, np.int64) >> 32
    n = cav_index.size
    if owner.size == 0 or n == 0:
        return np.zeros(n, np.int64)
    order = np.argsort(cav_index, kind="stable")
    pos = np.minimum(np.searchsorted(cav_index[order], owner), n - 1)
    hit = cav_index[order][pos] == owner
    return np.bincount(order[pos[hit]], minlength=n).astype(np.int64)


def controls_on(view: LongTermView, known: KnownVehicles, rel: Relative | None, config: Config,
                cavs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(u, e) of the CAVs at positions ``cavs`` (sorted; None: all of the view's) under the controller of MODEL 7.4
    (``controller.anticipative_terms``, the u and emergency flag of ``heuristic_controls``) with the knowledge
    ``known`` (``rel`` its lane-frame view, None: computed). Only those CAVs' pairs that can enter the law are
    evaluated (``controller.may_enter``: the others never change u or e; the law of one CAV does not depend on the
    others'), so the result equals the controller on the whole view, at a fraction of the cost (tested)."""
    obs = view.observers
    n = obs.speed_mps.size
    cavs = np.arange(n) if cavs is None else np.asarray(cavs, np.int64)
    pos = np.full(n, -1, np.int64)
    pos[cavs] = np.arange(cavs.size)
    if rel is None:  # the lane-frame view of the selected CAVs' pairs only
        known = known.take(pos[known.cav] >= 0)
        rel = relative_to(known, obs)
    keep = (pos[known.cav] >= 0) & may_enter(known, rel, obs, config.control)
    sub = known.take(keep)
    sub = replace(sub, cav=pos[sub.cav])
    sub_rel = Relative(*[getattr(rel, f.name)[keep] for f in fields(Relative)])
    sub_obs = Observers(*[getattr(obs, f.name)[cavs] for f in fields(Observers)])
    free, gap, stop = (x[cavs] for x in signal_inputs(view, config))
    u, e, _ = anticipative_terms(sub, sub_rel, sub_obs, free, gap, stop, config)
    return u, e


@dataclass(frozen=True)
class RequestReward:
    """The request reward of the CAVs of the view at τ + 1 (n_cav,) and its parts."""

    total: np.ndarray
    improvement_mps2: np.ndarray
    """|u(k⁻) − u*| − |u(k⁺) − u*| [m/s²]."""
    flag: np.ndarray
    """1[e(k⁻) ≠ e*] − 1[e(k⁺) ≠ e*]."""
    weight: np.ndarray
    """ρ_v."""
    items: np.ndarray
    """Reports delivered to the CAV in slot τ (that it still tracks or tracked)."""


def decision_improvement(view: LongTermView, known_minus: KnownVehicles, config: Config,
                         items: np.ndarray | None = None) -> RequestReward:
    """The reward of MODEL 14.4 (module docstring) for every CAV of ``view`` (the view at τ + 1: k⁺ = ``view.known``),
    given k⁻ (``known_minus``, ``cav`` = position in the view's CAVs). ``items`` (n_cav,): delivered reports per CAV;
    the reward is exactly 0 where it is 0 (None: computed everywhere). Reads the truth: a training signal only."""
    n = view.cav_rows.size
    items = np.ones(n, np.int64) if items is None else np.asarray(items, np.int64)
    got = np.flatnonzero(items > 0)
    zero = np.zeros(n)
    if got.size == 0:
        return RequestReward(zero, zero.copy(), zero.copy(), np.ones(n), items)
    dyn = config.traffic.dynamics
    u_plus, e_plus = controls_on(view, view.known, view.relative, config, got)
    u_minus, e_minus = controls_on(view, known_minus, None, config, got)
    truth = truth_knowledge(view, config.perception.share_range_m, cavs=got)
    u_star, e_star = controls_on(view, truth, None, config, got)
    snap, rows = view.snapshot, view.cav_rows
    v = snap.speed_mps[rows]
    lead = snap.leader_index[rows]
    has = lead >= 0
    v_l = np.where(has, snap.speed_mps[np.maximum(lead, 0)], v)
    gap = np.where(has, snap.gap_m[rows], np.inf)
    ttc = np.where(has, safety.time_to_collision_s(np.maximum(gap, 0.0), v, v_l), np.inf)
    rho = 1.0 + RISK_WEIGHT * (ttc < 2.0 * safety.risk_threshold_s(v, config.safety))
    span = dyn.accel_max_mps2 - dyn.emergency_accel_mps2
    gain, flag = zero.copy(), zero.copy()
    gain[got] = np.abs(u_minus - u_star) - np.abs(u_plus - u_star)
    flag[got] = (e_minus != e_star).astype(float) - (e_plus != e_star).astype(float)
    total = np.where(items > 0, rho * gain + span * flag, 0.0)
    return RequestReward(total, gain, flag, rho, items)


# ---------------------------------------------------------------------------------------------- environment side
class RequestLearning:
    """What :class:`~isac_cosim.env.core.EnvCore` does for the request learner (MODEL 14.4): holds the slot's
    residuals, makes the requests, logs the deliveries and computes the reward at τ + 1.

    ``base``: the request base (``HeuristicPolicy`` of ``agents.request_base``: ``ranking``, ``pick``,
    ``long_term``); ``own`` is False when it is the environment's driving base itself (its ``long_term`` then runs
    once per slot, as the driver's)."""

    def __init__(self, config: Config, base, own: bool) -> None:
        self.config = config
        self.base = base
        self.own = own
        self.scale = residual_scale(config)
        self.residual = np.zeros((0, config.agents.n_candidates))
        """(n_cav of the view, C) this long-term slot's residuals, in the view's CAV order."""
        self.log = DeliveryLog()
        self._keys = np.zeros(0, np.int64)
        self._targets = np.zeros(0, np.int64)
        self._cav_rows = np.zeros(0, np.int64)

    @classmethod
    def of(cls, config: Config, base_policy, request_base) -> RequestLearning | None:
        """None with ``agents.request_learner: none``; else on ``request_base`` or, when that is None, on the driving
        ``base_policy``, which must then be the baseline ``agents.request_base`` (UserError otherwise)."""
        from isac_cosim.errors import UserError

        agents = config.agents
        if agents.request_learner == "none":
            return None
        if request_base is None:
            if getattr(base_policy, "name", None) != agents.request_base:
                raise UserError(f"agents.request_base = {agents.request_base!r}: pass the policy object "
                                "(request_base=agents.policy.make_request_base(config)) unless it is the base policy")
            return cls(config, base_policy, own=False)
        return cls(config, request_base, own=True)

    def reset(self, separate: bool, seed: int) -> None:
        """A new episode: the request base's state (when it is not the co-simulation's policy) and the log."""
        if self.own and separate:
            self.base.reset(seed)
        self.log.clear()

    def open_long(self, view: LongTermView) -> None:
        """Start of long-term slot τ: the request base's long-term part (``voi_decision`` computes its decision VoI
        there) when it is not the driving base, and a fresh delivery log."""
        if self.own:
            self.base.long_term(view)
        self.log.clear()

    def set_action(self, action: np.ndarray | None, slot_of_view: np.ndarray, n_slots: int) -> int:
        """This slot's residuals from the action (N, C) of the CAV slots (None: zeros); CAVs without a slot get 0.
        Returns the entries outside [−1, 1] (clipped)."""
        c = self.config.agents.n_candidates
        self.residual = np.zeros((slot_of_view.size, c))
        if action is None:
            return 0
        a = np.asarray(action, np.float64)
        if a.shape != (n_slots, c):
            raise ValueError(f"request actions: expected shape {(n_slots, c)}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("request actions: non-finite values")
        bound = slot_of_view >= 0
        rows = a[slot_of_view[bound]]
        self.residual[bound] = np.clip(rows, -1.0, 1.0)
        return int(np.count_nonzero(np.abs(rows) > 1.0))

    def decide(self, short: ShortTermView) -> np.ndarray:
        """β (n_cav, C) of short-term slot ``short`` (:func:`learned_requests` on this slot's residuals), valid
        candidates only: what a deployed request actor does (``env/policy.py``), no log."""
        beta = np.asarray(learned_requests(self.base, short, self.residual, self.scale), bool)
        return beta & (short.candidates.rows >= 0)

    def requests(self, short: ShortTermView, sim) -> np.ndarray:
        """:meth:`decide`, with the CAVs' tracks of the requested pairs kept for the counterfactual first
        (:meth:`DeliveryLog.before`; ``sim``: the environment's ``CoSimulation``)."""
        beta = self.decide(short)
        rc, rk = np.nonzero(beta)
        vidx = sim.long_state.vehicle_index
        self._keys = PairIndex.key(vidx[short.cav_rows[rc]], vidx[short.candidates.rows[rc, rk]])
        self._targets = vidx[short.candidates.rows[rc, rk]]
        self._cav_rows = short.cav_rows[rc]
        self.log.before(sim.perception.knowledge, self._keys)
        return beta

    def after_short(self, short: ShortTermView, record, sim) -> None:
        """Log which requested pairs were delivered and fused: the CAV's bundle arrived and the network had a fresh
        track (what ``Perception.receive_reports`` fuses)."""
        if self._keys.size == 0:
            return
        got = np.isin(self._cav_rows, record.delivered_cav_rows)
        fresh = np.zeros(self._keys.size, bool)
        if got.any():
            fresh[got] = sim.perception.tracks.predict(self._targets[got], short.time_s,
                                                       self.config.perception.max_age_s)[0]
        self.log.after(self._keys, fresh)

    def close_long(self, sim, next_view: LongTermView | None, acted_ids: list, slots: np.ndarray, n_slots: int
                   ) -> tuple[np.ndarray, np.ndarray]:
        """The reward (N,) and delivered reports (N,) of the long-term slot just closed, for the CAV slots ``slots``
        that acted in it (SUMO ids ``acted_ids``), on ``next_view`` (τ + 1, after the perception's update); zeros
        where a CAV left or the episode ended (no τ + 1)."""
        reward = np.zeros(n_slots, np.float32)
        items = np.zeros(n_slots, np.int64)
        if next_view is not None and self.log.delivered.size:
            snap = next_view.snapshot
            cav_index = next_view.vehicle_index[next_view.cav_rows]
            keys, repl = self.log.counterfactual(sim.perception.knowledge, sim.perception.last_onboard, cav_index,
                                                 next_view.vehicle_index, snap.length_m, snap.width_m, snap.time_s)
            n_items = items_per_cav(keys, cav_index)
            known = next_view.known
            k_minus = without_delivered(known.take(n_items[known.cav] > 0), cav_index, keys, repl)
            r = decision_improvement(next_view, k_minus, self.config, n_items)
            pos = {v: i for i, v in enumerate(next_view.cav_ids)}
            for slot, vid in zip(slots.tolist(), acted_ids):
                i = pos.get(vid)
                if i is not None:
                    reward[slot], items[slot] = r.total[i], n_items[i]
        self.log.clear()
        return reward, items


__all__ = ["DeliveryLog", "REQUEST_BASES", "RISK_WEIGHT", "RequestLearning", "RequestReward", "WITHHOLD",
           "concat_known", "controls_on", "decision_improvement", "items_per_cav", "learned_requests", "residual_scale",
           "truth_knowledge", "without_delivered"]
