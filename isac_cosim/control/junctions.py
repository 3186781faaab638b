"""Yielding at unsignalised junctions (MODEL 7.4b), on the CAV's own knowledge.

Batched over n CAVs (arrays (n,)) and their P known pairs (``KnownVehicles``, arrays (P,)); F foe lanes per link
(``traffic/junctions.py``, ``JunctionMap``).

A CAV whose next link (``TrafficSnapshot.junction_link``: the connection from its lane to its route's next edge)
*yields* (another link of the junction prohibits it: the junction's request matrix, from the network file) and
whose stop line (the end of its lane, ``lane_end_m`` d) is within ``control.junction_lookahead_m`` (for the
last rule: any link with conflicts):

* Approach (the conservative rule for what it cannot see): its corner radars cover 30 m around it
  (``perception.range_side_m``) and its forward sectors look along its own road, so a foe on a crossing road farther
  away may be invisible unless V2X or an RSU report tells of it. The CAV therefore approaches a yielding link no
  faster than the speed from which it can still reach ``control.junction_approach_speed_mps`` at the stop line
  braking at ``control.junction_decel_mps2``: u ≤ (v_b − ϑ)/T_a, v_b = √(v_a² + 2 b max(d − ϑT_a, 0)), T_a = 1 s;
  from v_a it can stop within v_a²/(2|z_min|) of the line, before the conflict area of most junctions.
* Yield: a known vehicle (its track, never the truth) is a foe of the link when it is on one of the link's foe
  lanes with the right of way (``foe_prior``): its centre within half the foe lane's width plus half its own width
  plus :data:`GAP_CONFIDENCE` standard deviations of its position from the lane's axis (extended upstream to
  ``control.junction_lookahead_m``), at most ``control.junction_inside_m`` past that lane's stop line, and moving
  toward the junction (its speed along the lane at least half its speed, or stopped). Its time to the stop line is
  t_f = max(a − ℓ/2 − kσ_a, 0) / max(v_a + kσ_v, 0.1 m/s) (a its distance along the axis, ℓ its length, v_a its
  speed along the axis: estimates taken on the unsafe side, k = :data:`GAP_CONFIDENCE`). The CAV's time to clear
  the junction from where it is, accelerating at ``control.junction_accel_mps2``: t_c = (√(ϑ² + 2 a_c s) − ϑ)/a_c,
  s = d + the link's length across the junction + the CAV's length. The CAV yields iff some foe has t_f < t_c +
  ``control.junction_time_gap_s`` (for a mutual relation, equal rank, only if the foe also reaches its stop line
  first) and it can still stop before the line (ϑ²/(2|z_min|) ≤ d; otherwise it is committed and goes on): it stops
  at the line (the CTH law toward a stopped vehicle there, the signal stop of MODEL 7.4).
* Inside the junction: on any link (priority ones too) a known vehicle already past the stop line of a conflicting
  link's lane (its front, less kσ, beyond the line, at most ``control.junction_inside_m``) and moving across
  (faster than :data:`MOVING_MPS` along that lane; one stopped inside is waiting, for this CAV perhaps) makes the
  CAV brake toward its own stop line, whether or not it can stop there (a vehicle in the junction is not run into).
* Links at traffic lights and links without conflicts are not touched; a CAV on a junction lane has passed its
  decision.

What a CAV cannot see it cannot yield to: a foe beyond its sensors' reach that neither V2X nor an RSU report tells
of is not in its knowledge (on the spider of the lane corpus the junctions are wider than the corner radars' 30 m);
the approach bound is all the caution it has then. SUMO's own right of way (speed-mode bit 8,
``traffic.cav_speed_mode``) stays set; where SUMO still stops a CAV at a junction this counts as
``override_junction`` (``sim/loop.py``). With the safe-speed bit off SUMO did not stop a CAV in any run measured for
issue 21 (``override_junction`` = 0): these rules are what keeps a CAV out of an occupied junction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.config import Config
from isac_cosim.sim.types import KnownVehicles, Observers

GAP_CONFIDENCE = 2.0
"""Standard deviations by which the yield check takes each estimate on the unsafe side."""
APPROACH_HORIZON_S = 1.0
"""T_a, the look-ahead of the approach-speed bound [s]."""
MOVING_MPS = 1.0
"""A known vehicle inside the junction moving faster than this along its lane is crossing, not waiting [m/s]."""


@dataclass(frozen=True)
class JunctionDecision:
    """What :func:`junction_decisions` decided for n CAVs: ``approaching`` (n,) bool its next link yields and its
    stop line is within the look-ahead, ``yielding`` (n,) bool it stops at the line for a known foe (approaching
    with the right of way, or inside the junction),
    ``u_limit_mps2`` (n,) an upper bound on u (inf: none)."""

    approaching: np.ndarray
    yielding: np.ndarray
    u_limit_mps2: np.ndarray


def junction_decisions(known: KnownVehicles, obs: Observers, link: np.ndarray, stop_distance_m: np.ndarray,
                       junctions, config: Config) -> JunctionDecision:
    """The approach bound and the yield decision (module docstring) of n CAVs with next link ``link`` (n,) (−1:
    none) at ``stop_distance_m`` (n,) from their stop line, from the ``JunctionMap`` ``junctions``."""
    c, s = config.control, config.safety
    n = obs.speed_mps.size
    ell = np.asarray(link, np.int64)
    d = np.asarray(stop_distance_m, float)
    v = np.maximum(np.asarray(obs.speed_mps, float), 0.0)
    limit = np.full(n, np.inf)
    yielding = np.zeros(n, bool)
    ok = (ell >= 0) & np.isfinite(d)
    if junctions is None or junctions.n_links == 0:
        return JunctionDecision(np.zeros(n, bool), yielding, limit)
    safe_ell = np.clip(ell, 0, junctions.n_links - 1)
    active = ok & junctions.has_foes[safe_ell] & (d < c.junction_lookahead_m)
    approaching = active & junctions.yields[safe_ell]
    if not active.any():
        return JunctionDecision(approaching, yielding, limit)
    ta = APPROACH_HORIZON_S
    vb = np.sqrt(c.junction_approach_speed_mps ** 2 + 2.0 * c.junction_decel_mps2 * np.maximum(d - v * ta, 0.0))
    limit = np.where(approaching, (vb - v) / ta, np.inf)
    # the CAV's time to its stop line and to clear the junction
    a_c = c.junction_accel_mps2
    clear_m = np.maximum(d, 0.0) + junctions.cross_m[safe_ell] + obs.length_m
    t_clear = (np.sqrt(v ** 2 + 2.0 * a_c * clear_m) - v) / a_c
    t_line = (np.sqrt(v ** 2 + 2.0 * a_c * np.maximum(d, 0.0)) - v) / a_c
    inside_foe = np.zeros(n, bool)
    sel = np.flatnonzero(active[known.cav])
    if sel.size and junctions.foe_valid.shape[1]:
        # only pairs within reach of one of the link's foe stop lines can matter
        cav = known.cav[sel]
        lk = safe_ell[cav]
        end = junctions.foe_end_xy_m[lk]  # (p, F, 2)
        rel = end - known.x[sel, None, :2]
        reach = np.maximum(junctions.foe_length_m[lk], c.junction_lookahead_m)
        close = (junctions.foe_valid[lk] & ((rel ** 2).sum(axis=2) <= (reach + c.junction_inside_m + 50.0) ** 2)
                 ).any(axis=1)
        sel, cav, lk, end, rel, reach = sel[close], cav[close], lk[close], end[close], rel[close], reach[close]
    if sel.size and junctions.foe_valid.shape[1]:
        axis = junctions.foe_dir[lk]
        ax, ay = axis[..., 0], axis[..., 1]
        x = known.x[sel]
        cov = known.p[sel]
        along = rel[..., 0] * ax + rel[..., 1] * ay
        lateral = rel[..., 0] * ay - rel[..., 1] * ax

        def var(i: int, j: int, u: np.ndarray, w: np.ndarray) -> np.ndarray:
            """(p, F) variance of u·(state i, j) for the unit vectors (u, w) per foe lane."""
            return (u ** 2 * cov[:, i, i, None] + 2.0 * u * w * cov[:, i, j, None] + w ** 2 * cov[:, j, j, None])

        sd_along = np.sqrt(np.maximum(var(0, 1, ax, ay), 0.0))
        sd_lat = np.sqrt(np.maximum(var(0, 1, ay, -ax), 0.0))
        sd_v = np.sqrt(np.maximum(var(2, 3, ax, ay), 0.0))
        v_along = ax * x[:, 2, None] + ay * x[:, 3, None]
        speed = np.hypot(x[:, 2], x[:, 3])[:, None]
        k = GAP_CONFIDENCE
        half = 0.5 * known.length_m[sel][:, None]
        on_lane = (junctions.foe_valid[lk]
                   & (np.abs(lateral) < 0.5 * junctions.foe_width_m[lk] + 0.5 * known.width_m[sel][:, None]
                      + k * sd_lat)
                   & (along + half > -c.junction_inside_m) & (along - half < reach)
                   & ((v_along >= 0.5 * speed) | (speed < 0.5)))
        t_foe = np.maximum(along - half - k * sd_along, 0.0) / np.maximum(v_along + k * sd_v, 0.1)
        first = ~junctions.foe_mutual[lk] | (t_foe < t_line[cav][:, None])
        prior = (on_lane & junctions.foe_prior[lk] & first
                 & (t_foe < t_clear[cav][:, None] + c.junction_time_gap_s)).any(axis=1)
        inside = (on_lane & (along - half - k * sd_along < 0.0) & (v_along > MOVING_MPS)).any(axis=1)
        yielding[cav[prior]] = True
        inside_foe[cav[inside]] = True
    can_stop = v ** 2 / (2.0 * s.brake_mps2) <= d
    yielding = (yielding & approaching & can_stop) | (inside_foe & active)
    if yielding.any():
        law = (c.gain_gap * (d[yielding] - s.standstill_gap_m - s.time_headway_s * v[yielding])
               - c.gain_speed * v[yielding])
        limit[yielding] = np.minimum(limit[yielding], law)
    return JunctionDecision(approaching, yielding, limit)
