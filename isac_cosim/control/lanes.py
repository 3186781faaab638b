"""Lateral decisions of the CAVs (MODEL 7.4a): route-following lane choice and MOBIL gap acceptance, on the CAV's
own knowledge.

Batched over n CAVs (arrays (n,)) and their P known pairs (arrays (P,), ``KnownVehicles`` / ``Relative``).

* Lane choice from the map: ``TrafficSnapshot.route_lanes_m`` (n, K) holds, for each lane of the CAV's edge, how
  far along its route it can drive from where it is without a lane change (``traffic/lanemap.py``). The wanted
  lanes are those with the largest such distance; a CAV outside them needs ``n_changes`` changes toward the nearest,
  and the distance left to make them is its own lane's value. The urgency grows linearly from 0 to 1 over the last
  ``control.lane_change_urgency_m`` before that point (less ``control.lane_change_per_change_m`` per change).
* Gap acceptance (MOBIL safety criterion, Kesting, Treiber & Helbing 2007): the change to the adjacent lane is
  accepted iff the IDM deceleration of every known vehicle behind in the target lane (in it, or moving into it
  within :data:`LATERAL_HORIZON_S`: the new follower, with the CAV as its leader) and of the CAV behind every known
  vehicle ahead in it stays below b_safe, no known vehicle is alongside, and the unseen road behind the reach of
  the CAV's rear sensors (``perception.range_rear_m``, or the shadow of a known vehicle behind it in its own lane)
  could not hide a vehicle at ``control.phantom_speed_factor`` ×
  the CAV's allowed speed that would have to brake harder. Estimates enter on the unsafe side: gaps less, and the
  follower's speed more, :data:`GAP_CONFIDENCE` standard deviations. The IDM deceleration (interaction term only)
  is a·(1 − (s*/s)²), s* = s₀ + ϑT + ϑΔϑ/(2√(ab)), with s₀ = d₀, T = T_v of MODEL 7.5.
* A change once past :data:`COMMIT_FRACTION` of the lane width toward the target lane is completed.
* Longitudinal: a CAV in a lane that does not continue its route treats the point ``control.lane_end_margin_m``
  before its lane end as a stopped vehicle (the CTH law of the signal stop, MODEL 7.4): it stops before the lane end,
  never at it; an urgent change that is refused follows the known target-lane vehicle alongside or just ahead as a
  virtual leader (braking at most ``control.lane_change_idm_decel_mps2``) so that it falls behind it into the gap;
  during a change the CAV follows the new leader too.
* Lateral: the target is the adjacent lane's centre (lateral offset ±lane width); the loop q̈ = −2ω(q̇ − ṙ), ṙ =
  clip(−(ω/2)(q − q_target), ±``control.lane_change_lat_speed_mps``) at ω = ``control.lane_change_omega_rps``
  (critically damped where the lateral speed bound does not bind), executed by MODEL 7.1's dynamics through SUMO's
  sublane model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.config import Config
from isac_cosim.sim.types import KnownVehicles, Observers, Relative

GAP_CONFIDENCE = 2.0
"""Standard deviations by which a gap check takes each estimate on the unsafe side."""
LATERAL_HORIZON_S = 2.0
"""A known vehicle whose lateral speed estimate (bounded by the lane-change speed) takes it into the target lane
within this time counts as in it [s]."""
COMMIT_FRACTION = 0.25
"""A lane change whose lateral offset has passed this share of the lane width toward the target is completed."""
WANTED_TOLERANCE_M = 1.0
"""Lanes whose route continuation is within this of the best one are all wanted [m]."""
LARGE_OFFSET_FRACTION = 0.25
"""Lateral offsets beyond this share of the lane width (a change just completed) return to the centre with the
lane-change loop, not the slower lane keeping."""


@dataclass(frozen=True)
class LanePlan:
    """The route's lane choice for n CAVs: ``need`` (n,) bool a change is needed, ``direction`` (n,) int −1 right /
    +1 left / 0, ``n_changes`` (n,) int, ``distance_m`` (n,) distance left to make them (inf: none needed),
    ``urgency`` (n,) in [0, 1]."""

    need: np.ndarray
    direction: np.ndarray
    n_changes: np.ndarray
    distance_m: np.ndarray
    urgency: np.ndarray


@dataclass(frozen=True)
class LaneDecision:
    """What :func:`lane_decisions` decided for n CAVs: ``plan``, ``accepted`` (n,) bool the change to the adjacent
    lane is safe on the CAV's knowledge, ``changing`` (n,) bool it steers to the adjacent lane, ``target_offset_m``
    (n,) the lateral offset it steers to, ``u_limit_mps2`` (n,) an upper bound on u (inf: none)."""

    plan: LanePlan
    accepted: np.ndarray
    changing: np.ndarray
    target_offset_m: np.ndarray
    u_limit_mps2: np.ndarray


def lane_plan(route_lanes_m: np.ndarray, lane_index: np.ndarray, config: Config) -> LanePlan:
    """The lane choice (module docstring) from ``route_lanes_m`` (n, K) and each CAV's lane index (n,)."""
    cont = np.asarray(route_lanes_m, float)
    n = cont.shape[0]
    j = np.asarray(lane_index, np.int64)
    need = np.zeros(n, bool)
    direction = np.zeros(n, np.int64)
    changes = np.zeros(n, np.int64)
    distance = np.full(n, np.inf)
    urgency = np.zeros(n)
    if n == 0 or cont.shape[1] == 0:
        return LanePlan(need, direction, changes, distance, urgency)
    k = cont.shape[1]
    inside = (j >= 0) & (j < k)
    safe_j = np.clip(j, 0, k - 1)
    own = np.where(inside, cont[np.arange(n), safe_j], np.nan)
    valid = ~np.isnan(cont)
    best = np.max(np.where(valid, cont, -np.inf), axis=1)
    with np.errstate(invalid="ignore"):
        wanted = valid & (cont >= best[:, None] - WANTED_TOLERANCE_M) & (best[:, None] > -np.inf)
        need = inside & ~np.isnan(own) & wanted.any(axis=1) & ~wanted[np.arange(n), safe_j]
    dist_lane = np.where(wanted, np.abs(np.arange(k)[None, :] - j[:, None]), k + 1)
    target = np.argmin(dist_lane, axis=1)
    direction = np.where(need, np.sign(target - j), 0).astype(np.int64)
    changes = np.where(need, np.abs(target - j), 0).astype(np.int64)
    distance = np.where(need, np.maximum(np.nan_to_num(own, nan=np.inf, neginf=0.0), 0.0), np.inf)
    c = config.control
    with np.errstate(invalid="ignore"):
        room = distance - changes * c.lane_change_per_change_m
        urgency = np.where(need, np.clip(1.0 - room / c.lane_change_urgency_m, 0.0, 1.0), 0.0)
    return LanePlan(need, direction, changes, distance, urgency)


def idm_deceleration(gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray, config: Config
                     ) -> np.ndarray:
    """(m,) the IDM interaction acceleration a·(1 − (s*/s)²) of a follower at ``speed_mps`` behind a leader at
    ``leader_speed_mps`` with bumper gap ``gap_m`` (≤ 0: −inf)."""
    c, s = config.control, config.safety
    v = np.maximum(np.asarray(speed_mps, float), 0.0)
    dv = v - np.asarray(leader_speed_mps, float)
    star = s.standstill_gap_m + np.maximum(v * s.time_headway_s + v * dv / (
        2.0 * np.sqrt(c.lane_change_idm_accel_mps2 * c.lane_change_idm_decel_mps2)), 0.0)
    gap = np.asarray(gap_m, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = c.lane_change_idm_accel_mps2 * (1.0 - (star / gap) ** 2)
    return np.where(gap > 0.0, out, -np.inf)


@dataclass(frozen=True)
class GapCheck:
    """The gap check of n CAVs toward their target lane: ``safe`` (n,) bool; ``blocker`` (n,) int64 the pair of the
    known target-lane vehicle alongside or nearest ahead (−1: none), the one to fall behind; ``leader`` (n,) int64
    the pair of the nearest known vehicle ahead in the target lane (−1: none); ``visible_m`` (n,) how far behind its
    rear the CAV can see into the target lane."""

    safe: np.ndarray
    blocker: np.ndarray
    leader: np.ndarray
    visible_m: np.ndarray


def gap_check(known: KnownVehicles, rel: Relative, obs: Observers, direction: np.ndarray, free_speed_mps: np.ndarray,
              config: Config) -> GapCheck:
    """MOBIL's safety criterion on the CAVs' knowledge (module docstring) for a change by ``direction`` (n,) lanes
    (±1; 0 = no check, safe False)."""
    n = obs.speed_mps.size
    c = known.cav
    b_safe = config.control.lane_change_b_safe_mps2
    k = GAP_CONFIDENCE
    d = np.asarray(direction, np.int64)
    w = obs.lane_width_m
    v = obs.speed_mps
    target = (d * w)[c]
    sd_q = np.sqrt(np.maximum(rel.lane_offset_var_m2, 0.0))
    sd_gap = np.sqrt(np.maximum(rel.gap_var_m2, 0.0))
    sd_v = np.sqrt(np.maximum(rel.speed_var_m2ps2, 0.0))
    half_w = 0.5 * w[c]
    reach = 0.5 * known.width_m + k * sd_q
    # in the target lane now, or moving into it within LATERAL_HORIZON_S (a vehicle two lanes over that changes
    # into the same lane)
    drift = np.clip(rel.lateral_speed_mps, -config.control.lane_change_lat_speed_mps,
                    config.control.lane_change_lat_speed_mps) * LATERAL_HORIZON_S
    ahead_lat = np.abs(rel.lane_offset_m - target)
    moved_lat = np.abs(rel.lane_offset_m + drift - target)
    in_target = (d[c] != 0) & (np.minimum(ahead_lat, moved_lat) < half_w + reach)
    in_own = np.abs(rel.lane_offset_m) < half_w
    cav_len = obs.length_m[c]
    ahead = rel.gap_m - k * sd_gap > 0.0
    behind_gap = -rel.gap_m - cav_len - known.length_m  # the follower's front to the CAV's rear
    behind = behind_gap - k * sd_gap > 0.0
    alongside = in_target & ~ahead & ~behind
    worst = np.zeros(n)
    lead_sel = in_target & ahead
    a_cav = idm_deceleration(rel.gap_m - k * sd_gap, v[c], rel.speed_mps - k * sd_v, config)
    np.minimum.at(worst, c[lead_sel], a_cav[lead_sel])
    fol_sel = in_target & behind
    a_fol = idm_deceleration(behind_gap - k * sd_gap, rel.speed_mps + k * sd_v, v[c], config)
    np.minimum.at(worst, c[fol_sel], a_fol[fol_sel])
    # how far the rear sensors see into the target lane: their range, or the shadow of a known own-lane follower
    perc = config.perception
    visible = np.full(n, max(perc.range_rear_m, perc.range_side_m))
    shade = in_own & behind & ~in_target
    if shade.any():
        lateral = np.abs(target[shade]) - 0.5 * known.width_m[shade]
        to_front = np.maximum(behind_gap[shade], 0.0) + 0.5 * cav_len[shade]
        edge = np.maximum(0.5 * known.width_m[shade] - np.abs(rel.lane_offset_m[shade]), 1e-3)
        shadow = np.maximum(lateral, 0.0) * to_front / edge - 0.5 * cav_len[shade]
        np.minimum.at(visible, c[shade], np.maximum(shadow, behind_gap[shade]))
    known_follower = np.full(n, np.inf)
    np.minimum.at(known_follower, c[fol_sel], behind_gap[fol_sel])
    unseen = visible < known_follower  # the first vehicle behind could hide beyond the visible reach
    free = np.where(np.isfinite(free_speed_mps), free_speed_mps, config.traffic.dynamics.speed_max_mps)
    phantom = idm_deceleration(visible, config.control.phantom_speed_factor * free, v, config)
    worst = np.where(unseen, np.minimum(worst, phantom), worst)
    blocked = np.zeros(n, bool)
    blocked[c[alongside]] = True
    safe = (d != 0) & ~blocked & (worst >= -b_safe)
    # the vehicle to fall behind (alongside or nearest ahead) and the new leader
    blocker = _nearest(c, np.where(in_target & (rel.gap_m > -(cav_len + known.length_m)), rel.gap_m, np.inf), n)
    leader = _nearest(c, np.where(lead_sel, rel.gap_m, np.inf), n)
    return GapCheck(safe, blocker, leader, visible)


def _nearest(cav: np.ndarray, key: np.ndarray, n: int) -> np.ndarray:
    """(n,) the pair with the smallest finite ``key`` per CAV (−1: none)."""
    out = np.full(n, -1, np.int64)
    ok = np.flatnonzero(np.isfinite(key))
    if ok.size:
        order = ok[np.lexsort((key[ok], cav[ok]))]
        first = np.unique(cav[order], return_index=True)[1]
        out[cav[order[first]]] = order[first]
    return out


def _follow(gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray, config: Config) -> np.ndarray:
    """The CTH law toward a leader (or a stop point with leader speed 0) (m,), MODEL 7.4."""
    c, s = config.control, config.safety
    return (c.gain_gap * (gap_m - s.standstill_gap_m - s.time_headway_s * speed_mps)
            + c.gain_speed * (leader_speed_mps - speed_mps))


def lane_decisions(known: KnownVehicles, rel: Relative, obs: Observers, route_lanes_m: np.ndarray,
                   lane_index: np.ndarray, free_speed_mps: np.ndarray, config: Config) -> LaneDecision:
    """The lane plan, gap check, lateral target and longitudinal bound of n CAVs (module docstring)."""
    n = obs.speed_mps.size
    plan = lane_plan(route_lanes_m, lane_index, config)
    w = obs.lane_width_m
    q = obs.lateral_offset_m
    v = obs.speed_mps
    # a change under way: past the commit share toward a neighbour lane (the plan may already be satisfied by it)
    committed = plan.need & (plan.direction * q > COMMIT_FRACTION * w)
    check = gap_check(known, rel, obs, plan.direction, free_speed_mps, config)
    accepted = plan.need & check.safe
    changing = accepted | committed
    target = np.where(changing, plan.direction * w, 0.0)
    limit = np.full(n, np.inf)
    stop = plan.need & np.isfinite(plan.distance_m)
    if stop.any():
        gap = plan.distance_m[stop] - config.control.lane_end_margin_m
        limit[stop] = _follow(gap, v[stop], np.zeros(int(stop.sum())), config)
    lead = changing & (check.leader >= 0)
    if lead.any():
        p = check.leader[lead]
        limit[lead] = np.minimum(limit[lead], _follow(rel.gap_m[p], v[lead], rel.speed_mps[p], config))
    wait = plan.need & ~changing & (plan.urgency > 0.0) & (check.blocker >= 0)
    if wait.any():
        p = check.blocker[wait]
        law = _follow(rel.gap_m[p], v[wait], rel.speed_mps[p], config)
        limit[wait] = np.minimum(limit[wait], np.maximum(law, -config.control.lane_change_idm_decel_mps2))
    return LaneDecision(plan, accepted, changing, target, limit)


def lane_change_steer(lateral_offset_m: np.ndarray, target_offset_m: np.ndarray, heading_rel_rad: np.ndarray,
                      speed_mps: np.ndarray, config: Config) -> np.ndarray:
    """Steering α (n,) toward ``target_offset_m`` with the bounded lateral speed of the module docstring."""
    c, dyn = config.control, config.traffic.dynamics
    w = c.lane_change_omega_rps
    v = np.maximum(np.asarray(speed_mps, float), 1.0)
    err = np.asarray(lateral_offset_m, float) - np.asarray(target_offset_m, float)
    rate = np.clip(-0.5 * w * err, -c.lane_change_lat_speed_mps, c.lane_change_lat_speed_mps)
    qdot = v * np.asarray(heading_rel_rad, float)
    alpha = dyn.length_m * (-2.0 * w * (qdot - rate)) / v**2
    return np.clip(alpha, -dyn.steer_max_rad, dyn.steer_max_rad)
