"""The anticipative controller of MODEL 7.4 and lane keeping: the CAV control every heuristic baseline drives with.

It acts on a CAV's own knowledge (``perception.KnownVehicles`` in its lane frame, ``perception.Relative``), never on
the truth; fed with the truth (``genie``) it is the upper bound of the same law. Batched over CAVs and known pairs,
arrays (n,) per CAV and (P,) per pair.

* Relevant vehicles: the first k ≤ ``control.lookahead_vehicles`` known vehicles ahead in the CAV's lane, and every
  known vehicle in an adjacent lane, ahead or alongside, predicted to enter the lane within H_cut (its lateral
  distance to the lane edge closed at its lateral speed, both taken :data:`CUTIN_CONFIDENCE` standard deviations on
  the safe side).
* Per relevant vehicle j the CTH law u_j = k_e·(Δq_j − d_j) + k_v·(ϑ_j − ϑ_v) + k_a·â_j: Δq_j the estimated gap (for a
  cut-in, at its predicted entry), d_j = k·(d_0 + T_v·ϑ_v) + the lengths of the k − 1 vehicles in between
  (d_0 + T_v·ϑ_v for a cut-in), â_j = a_j/(1 + var(a_j)).
* A red light, or a yellow the CAV can stop for at |z_min|, is a stopped vehicle at its stop line (signal phase and
  timing over V2X, MODEL 7.2).
* u = min(u_cruise, min_j u_j) clipped to [z_min, z_max], u_cruise = k_c·(ϑ_free − ϑ_v).
* Emergency rule: an estimated TTC to any relevant vehicle below δ_react_cav + ϑ_v/|z_emerg| commands u = z_emerg;
  for vehicles ahead in the lane only where the lane assignment is confident (``perception.confidently_in_lane``:
  tyre-limit braking is not triggered by a neighbour whose lateral position is poorly known).
* Lateral decisions (MODEL 7.4a, ``control/lanes.py``): route-following lane changes with MOBIL gap acceptance on
  the CAV's knowledge, the stop before a lane end that does not continue the route, the slow-down behind a target
  gap; they bound u from above (never below an emergency brake) and steer with the lane-change loop.
* Unsignalised junctions (MODEL 7.4b, ``control/junctions.py``): a CAV whose next link yields by the network's right
  of way approaches it at a speed from which it can stop at the stop line and stops there for the foes it knows of
  that reach the junction within its clearing time plus a gap; an upper bound on u as well.
* Lane keeping: the linearised lateral dynamics q̈ ≈ ϑ² α / D_v closed with a critically damped loop of natural
  frequency ω: α = −D_v (ω² q + 2ω ϑ ψ) / ϑ², clipped to ±α_max.

:func:`cth_acceleration` is the single-leader law (k = 1, no anticipation), kept as the building block and for
tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.config import Config, ControlConfig, DynamicsConfig, SafetyConfig
from isac_cosim.control.junctions import junction_decisions
from isac_cosim.control.lanes import LARGE_OFFSET_FRACTION, lane_change_steer, lane_decisions
from isac_cosim.safety import spacing_error_m
from isac_cosim.sim.perception import confidently_in_lane, in_lane_ahead
from isac_cosim.sim.types import KnownVehicles, LongTermView, Observers, Relative

ACCEL_PRIOR_STD_MPS2 = 1.0
"""Prior spread of a vehicle's acceleration: an estimate with variance var is shrunk by 1/(1 + var/σ₀²)
(MODEL 7.4's â = a/(1 + var(a)) with σ₀ = 1 m/s²)."""
MIN_LATERAL_SPEED_MPS = 0.1
"""Slower lateral motion toward the lane is drift, not a cut-in."""
CUTIN_CONFIDENCE = 2.0
"""A cut-in is predicted from the distance to the lane edge plus, and the lateral speed toward the lane less, this
many standard deviations of their estimates: a vehicle the CAV knows only coarsely (e.g. from a network track, whose
lateral position and speed the RSUs' geometry observes poorly) is not braked for on noise."""
STOP_STATES = frozenset("ryu")
"""SUMO signal states that mean stop: red, yellow, red-yellow."""


def shrunk_accel(accel_mps2: np.ndarray, var_m2ps4: np.ndarray) -> np.ndarray:
    """â = a/(1 + var/σ₀²); unknown (NaN) accelerations and infinite variances give 0."""
    a = np.nan_to_num(np.asarray(accel_mps2, float))
    var = np.where(np.isfinite(var_m2ps4), var_m2ps4, np.inf)
    return a / (1.0 + var / ACCEL_PRIOR_STD_MPS2**2)


def cth_acceleration(gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray,
                     leader_accel_mps2: np.ndarray, free_speed_mps: np.ndarray, safety: SafetyConfig,
                     control: ControlConfig, dyn: DynamicsConfig, leader_accel_var: np.ndarray | None = None
                     ) -> np.ndarray:
    """The single-leader CTH law with cruise (n,): ``gap_m``/``leader_speed_mps`` NaN = no leader; accel NaN = unknown;
    ``leader_accel_var`` None = exact."""
    speed = np.asarray(speed_mps, float)
    free = np.where(np.isfinite(free_speed_mps), free_speed_mps, dyn.speed_max_mps)
    cruise = control.cruise_gain * (free - speed)
    known = np.isfinite(gap_m) & np.isfinite(leader_speed_mps)
    gap = np.where(known, gap_m, 0.0)
    lead_v = np.where(known, leader_speed_mps, speed)
    var = np.zeros(speed.shape) if leader_accel_var is None else leader_accel_var
    lead_a = np.where(known, shrunk_accel(leader_accel_mps2, var), 0.0)
    follow = (control.gain_gap * spacing_error_m(gap, speed, safety) + control.gain_speed * (lead_v - speed)
              + control.gain_accel * lead_a)
    u = np.where(known, np.minimum(cruise, follow), cruise)
    return np.clip(u, dyn.accel_min_mps2, dyn.accel_max_mps2)


def lane_keeping_steer(lateral_offset_m: np.ndarray, heading_rel_rad: np.ndarray, speed_mps: np.ndarray,
                       control: ControlConfig, dyn: DynamicsConfig) -> np.ndarray:
    """Steering α (n,) that returns the CAV to its lane centre (critically damped)."""
    w = control.lane_keep_omega_rps
    v = np.maximum(np.asarray(speed_mps, float), 1.0)
    alpha = -dyn.length_m * (w * w * np.asarray(lateral_offset_m) + 2.0 * w * v * np.asarray(heading_rel_rad)) / v**2
    return np.clip(alpha, -dyn.steer_max_rad, dyn.steer_max_rad)


@dataclass(frozen=True)
class Relevance:
    """The relevant vehicles of MODEL 7.4 among P known pairs: ``rank`` (P,) k of in-lane vehicles ahead (0: not),
    ``cutin`` (P,) bool, ``entry_s`` (P,) predicted time to enter the lane (inf: never), ``gap_m`` (P,) the gap the
    law uses (at entry for cut-ins), ``desired_m`` (P,) d_j, ``ttc_s`` (P,) estimated TTC (inf: not closing)."""

    rank: np.ndarray
    cutin: np.ndarray
    entry_s: np.ndarray
    gap_m: np.ndarray
    desired_m: np.ndarray
    ttc_s: np.ndarray

    @property
    def relevant(self) -> np.ndarray:
        """(P,) bool: the pair counts for the controller (an in-lane vehicle ahead of rank ≥ 1, or a cut-in;
        MODEL 7.4)."""
        return (self.rank > 0) | self.cutin


def _cutin_condition(known: KnownVehicles, rel: Relative, obs: Observers, control: ControlConfig
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per known pair, from its own estimate alone: (whether it is predicted to cut in within H_cut (P,) bool, the
    entry time (P,) [s], the gap at entry (P,) [m]). :func:`relevance` makes it a cut-in where it is not followed."""
    c = known.cav
    v = obs.speed_mps[c]
    half_lane = 0.5 * obs.lane_width_m[c]
    q = rel.lane_offset_m
    near_side = np.abs(q) - 0.5 * known.width_m
    to_edge = near_side - half_lane + CUTIN_CONFIDENCE * np.sqrt(np.maximum(rel.lane_offset_var_m2, 0.0))
    toward = -np.sign(q) * rel.lateral_speed_mps - CUTIN_CONFIDENCE * np.sqrt(rel.lateral_speed_var_m2ps2)
    adjacent = (np.abs(q) >= half_lane) & (near_side <= 3.0 * half_lane)
    alongside_or_ahead = rel.gap_m > -(known.length_m + obs.length_m[c])
    with np.errstate(divide="ignore", invalid="ignore"):
        entry = np.where(to_edge <= 0.0, 0.0, np.where(toward > MIN_LATERAL_SPEED_MPS, to_edge / toward, np.inf))
    gap_entry = rel.gap_m + (rel.speed_mps - v) * np.where(np.isfinite(entry), entry, 0.0)
    possible = adjacent & alongside_or_ahead & (entry <= control.cutin_horizon_s) & (gap_entry > -known.length_m)
    return possible, entry, gap_entry


def may_enter(known: KnownVehicles, rel: Relative, obs: Observers, control: ControlConfig) -> np.ndarray:
    """(P,) bool: the known pairs that can enter the law whatever else the CAV knows, in its lane ahead (the ones
    :func:`relevance` ranks) or predicted to cut in. A pair outside this set is never relevant and never changes
    u or the emergency flag, however the CAV's other knowledge changes (the decision VoI drops it, MODEL 8.1)."""
    return in_lane_ahead(rel, known, obs) | _cutin_condition(known, rel, obs, control)[0]


def relevance(known: KnownVehicles, rel: Relative, obs: Observers, safety: SafetyConfig, control: ControlConfig
              ) -> Relevance:
    """Which known vehicles the law follows, with their gaps, desired gaps and TTCs (module docstring)."""
    c = known.cav
    v = obs.speed_mps[c]
    p = c.size
    rank = np.zeros(p, np.int64)
    desired = np.full(p, np.inf)
    ahead = np.flatnonzero(in_lane_ahead(rel, known, obs))
    if ahead.size:
        order = ahead[np.lexsort((rel.gap_m[ahead], c[ahead]))]
        group = c[order]
        first = np.searchsorted(group, group, side="left")
        k = np.arange(order.size) - first + 1
        lengths = np.cumsum(known.length_m[order])
        before = lengths - known.length_m[order] - np.where(first > 0, lengths[np.maximum(first - 1, 0)], 0.0)
        keep = k <= control.lookahead_vehicles
        rank[order[keep]] = k[keep]
        desired[order[keep]] = (k[keep] * (safety.standstill_gap_m + safety.time_headway_s * v[order[keep]])
                                + before[keep])
    possible, entry, gap_entry = _cutin_condition(known, rel, obs, control)
    closing = v - rel.speed_mps
    gap = rel.gap_m.copy()
    cut = possible & (rank == 0)
    gap[cut] = gap_entry[cut]
    desired[cut] = safety.standstill_gap_m + safety.time_headway_s * v[cut]
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing > 0, np.maximum(gap, 0.0) / closing, np.inf)
    ttc = np.where(cut, np.where(gap_entry <= 0.0, entry, entry + ttc), ttc)
    return Relevance(rank, cut, np.where(cut, entry, np.inf), gap, desired, ttc)


def anticipative_acceleration(known: KnownVehicles, rel: Relative, obs: Observers, free_speed_mps: np.ndarray,
                              signal_gap_m: np.ndarray, signal_stop: np.ndarray, cfg: Config
                              ) -> tuple[np.ndarray, np.ndarray]:
    """u (n,) and the emergency flag (n,) of MODEL 7.4 for n CAVs. ``signal_gap_m`` (n,) distance to the next stop
    line (inf: none), ``signal_stop`` (n,) bool: the signal there means stop (only used with
    ``control.stop_at_signals``)."""
    u, emergency, _ = anticipative_terms(known, rel, obs, free_speed_mps, signal_gap_m, signal_stop, cfg)
    return u, emergency


def anticipative_terms(known: KnownVehicles, rel: Relative, obs: Observers, free_speed_mps: np.ndarray,
                       signal_gap_m: np.ndarray, signal_stop: np.ndarray, cfg: Config
                       ) -> tuple[np.ndarray, np.ndarray, Relevance]:
    """:func:`anticipative_acceleration` and the :class:`Relevance` of the P known pairs it used (the decision VoI,
    MODEL 8.1, needs to know whether a vehicle entered the law)."""
    safety, control, dyn = cfg.safety, cfg.control, cfg.traffic.dynamics
    n = obs.speed_mps.size
    v = obs.speed_mps
    free = np.where(np.isfinite(free_speed_mps), free_speed_mps, dyn.speed_max_mps)
    u = control.cruise_gain * (free - v)
    r = relevance(known, rel, obs, safety, control)
    sel = np.flatnonzero(r.relevant)
    emergency = np.zeros(n, bool)
    if sel.size:
        c = known.cav[sel]
        law = (control.gain_gap * (r.gap_m[sel] - r.desired_m[sel]) + control.gain_speed * (rel.speed_mps[sel] - v[c])
               + control.gain_accel * shrunk_accel(rel.accel_mps2[sel], rel.accel_var_m2ps4[sel]))
        np.minimum.at(u, c, law)
        limit = control.react_s + v[c] / abs(dyn.emergency_accel_mps2)
        sure = r.cutin[sel] | confidently_in_lane(rel, known, obs)[sel]
        emergency[c[(r.ttc_s[sel] < limit) & sure]] = True
    if control.stop_at_signals:
        stop = np.asarray(signal_stop, bool) & np.isfinite(signal_gap_m)
        if stop.any():
            law = (control.gain_gap * (signal_gap_m[stop] - safety.standstill_gap_m - safety.time_headway_s * v[stop])
                   - control.gain_speed * v[stop])
            u[stop] = np.minimum(u[stop], law)
    u = np.clip(u, dyn.accel_min_mps2, dyn.accel_max_mps2)
    return np.where(emergency, dyn.emergency_accel_mps2, u), emergency, r


def signal_stop(tls_state: np.ndarray, tls_distance_m: np.ndarray, speed_mps: np.ndarray, safety: SafetyConfig
                ) -> np.ndarray:
    """(n,) bool: the next signal means stop for this CAV: red, or yellow with room to stop at |z_min|
    (ϑ²/(2|z_min|) ≤ distance)."""
    state = np.array([s[:1] for s in np.asarray(tls_state).tolist()], dtype=object)
    red = np.isin(state, sorted(STOP_STATES - {"y"}))
    yellow = state == "y"
    room = np.asarray(speed_mps) ** 2 / (2.0 * safety.brake_mps2) <= np.asarray(tls_distance_m)
    return red | (yellow & room)


def signal_inputs(view: LongTermView, config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(free speed, distance to the next stop line, the signal there means stop) of every CAV of the view (n_cav,)
    each: the controller's inputs besides the knowledge (the CAV's own state and SPaT, MODEL 7.2, 7.4)."""
    snap, rows = view.snapshot, view.cav_rows
    stop = signal_stop(snap.tls_state[rows], snap.tls_distance_m[rows], snap.speed_mps[rows], config.safety)
    return snap.allowed_speed_mps[rows], snap.tls_distance_m[rows], stop


def heuristic_controls(view: LongTermView, config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, α, emergency) of every CAV of the view (n_cav,) each: the anticipative controller on the CAV's own
    knowledge (``view.known``) and lane keeping. The controls of every heuristic baseline and the base of the RL
    environment's residual actions."""
    u, alpha, emergency, _ = heuristic_terms(view, config)
    return u, alpha, emergency


def heuristic_terms(view: LongTermView, config: Config) -> tuple[np.ndarray, np.ndarray, np.ndarray, Relevance]:
    """:func:`heuristic_controls` and the :class:`Relevance` of the view's known pairs (what the decision VoI of
    MODEL 8.1 compares against, ``decision_voi.decision_voi_bits``)."""
    snap, rows = view.snapshot, view.cav_rows
    inputs = signal_inputs(view, config)
    u, emergency, relevance_ = anticipative_terms(view.known, view.relative, view.observers, *inputs, config)
    alpha = lane_keeping_steer(snap.lateral_offset_m[rows], view.heading_rel_rad, snap.speed_mps[rows],
                               config.control, config.traffic.dynamics)
    if config.control.lane_change and snap.route_lanes_m.shape[1] and rows.size:
        u, alpha = _with_lane_changes(view, config, inputs[0], u, alpha, emergency)
    if config.control.junction_yield and snap.junctions is not None and rows.size:
        u = _with_junctions(view, config, u, emergency)
    return u, alpha, emergency, relevance_


def _with_junctions(view: LongTermView, config: Config, u: np.ndarray, emergency: np.ndarray) -> np.ndarray:
    """u (n,) with the junction rules of MODEL 7.4b (``control/junctions.py``): the approach bound of a yielding link
    and the stop for a known foe, below the law's u (not below an emergency brake)."""
    snap, rows = view.snapshot, view.cav_rows
    dec = junction_decisions(view.known, view.observers, snap.junction_link[rows], snap.lane_end_m[rows],
                             snap.junctions, config)
    if not dec.approaching.any():
        return u
    dyn = config.traffic.dynamics
    bounded = np.clip(np.minimum(u, dec.u_limit_mps2), dyn.accel_min_mps2, dyn.accel_max_mps2)
    return np.where(emergency, u, bounded)


def _with_lane_changes(view: LongTermView, config: Config, free_speed_mps: np.ndarray, u: np.ndarray,
                       alpha: np.ndarray, emergency: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """u and α (n,) with the lateral decisions of MODEL 7.4a (``control/lanes.py``): the longitudinal bound (lane
    end, target gap, new leader) below the law's u (not below an emergency brake), the lane-change loop where the CAV
    changes lanes or returns from a large offset."""
    snap, rows = view.snapshot, view.cav_rows
    dec = lane_decisions(view.known, view.relative, view.observers, snap.route_lanes_m[rows], snap.lane_index[rows],
                         free_speed_mps, config)
    dyn = config.traffic.dynamics
    bounded = np.clip(np.minimum(u, dec.u_limit_mps2), dyn.accel_min_mps2, dyn.accel_max_mps2)
    u = np.where(emergency, u, bounded)
    q = snap.lateral_offset_m[rows]
    steer = dec.changing | (np.abs(q) > LARGE_OFFSET_FRACTION * snap.lane_width_m[rows])
    if steer.any():
        alpha = np.where(steer, lane_change_steer(q, dec.target_offset_m, view.heading_rel_rad, snap.speed_mps[rows],
                                                  config), alpha)
    return u, alpha
