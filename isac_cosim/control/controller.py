"""Heuristic CAV control laws (MODEL 7): constant-time-headway car following and lane keeping.

These are the default long-term decisions of the heuristic policies; learned policies replace them. Pure and
batched over CAVs, arrays of shape (n,).

* CTH following: u = k_e·e + k_v·(ϑ_{v−1} − ϑ_v) + k_a·ẑ_{v−1}, with e = Δq − (d_0 + T_v ϑ_v) and the leader's
  acceleration ẑ_{v−1} only where it is known (a V2X broadcast, or an ISAC track weighed by its variance), else 0;
* cruise: u = k_c·(ϑ_free − ϑ_v) towards the speed SUMO would drive freely;
* u = min(cruise, following), clipped to [accel_min, accel_max];
* lane keeping: the linearised lateral dynamics q̈ ≈ ϑ² α / D_v are closed with a critically damped loop of
  natural frequency ω: α = −D_v (ω² q + 2ω ϑ ψ) / ϑ², clipped to ±α_max.
"""

from __future__ import annotations

import numpy as np

from isac_cosim.config import Config, DynamicsConfig, SafetyConfig
from isac_cosim.safety import spacing_error_m
from isac_cosim.sim.types import LongTermView

ACCEL_PRIOR_STD_MPS2 = 1.0
"""Prior spread of a leader's acceleration, used to weigh an uncertain estimate in the feed-forward [m/s²]."""


def cth_acceleration(gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray,
                     leader_accel_mps2: np.ndarray, free_speed_mps: np.ndarray, safety: SafetyConfig,
                     dyn: DynamicsConfig, leader_accel_var: np.ndarray | None = None) -> np.ndarray:
    """Acceleration command u (n,). ``gap_m``/``leader_speed_mps`` NaN = no leader known; accel NaN = unknown.

    An uncertain leader acceleration (variance ``leader_accel_var``) is shrunk towards 0 by the Bayes factor
    σ₀²/(σ₀² + var) with the prior σ₀ = :data:`ACCEL_PRIOR_STD_MPS2` (exact values, e.g. V2X, pass unchanged)."""
    speed = np.asarray(speed_mps, float)
    free = np.where(np.isfinite(free_speed_mps), free_speed_mps, dyn.speed_max_mps)
    cruise = safety.cruise_gain * (free - speed)
    known = np.isfinite(gap_m) & np.isfinite(leader_speed_mps)
    gap = np.where(known, gap_m, 0.0)
    lead_v = np.where(known, leader_speed_mps, speed)
    lead_a = np.where(known & np.isfinite(leader_accel_mps2), leader_accel_mps2, 0.0)
    if leader_accel_var is not None:
        prior = ACCEL_PRIOR_STD_MPS2**2
        var = np.where(np.isfinite(leader_accel_var), leader_accel_var, np.inf)
        lead_a = lead_a * prior / (prior + var)
    follow = (safety.cth_gain_gap * spacing_error_m(gap, speed, safety)
              + safety.cth_gain_speed * (lead_v - speed) + safety.cth_gain_accel * lead_a)
    u = np.where(known, np.minimum(cruise, follow), cruise)
    return np.clip(u, dyn.accel_min_mps2, dyn.accel_max_mps2)


def lane_keeping_steer(lateral_offset_m: np.ndarray, heading_rel_rad: np.ndarray, speed_mps: np.ndarray,
                       safety: SafetyConfig, dyn: DynamicsConfig) -> np.ndarray:
    """Steering α (n,) that returns the CAV to its lane centre (critically damped)."""
    w = safety.lane_keep_omega_rps
    v = np.maximum(np.asarray(speed_mps, float), 1.0)
    alpha = -dyn.length_m * (w * w * np.asarray(lateral_offset_m) + 2.0 * w * v * np.asarray(heading_rel_rad)) / v**2
    return np.clip(alpha, -dyn.steer_max_rad, dyn.steer_max_rad)


def heuristic_controls(view: LongTermView, config: Config) -> tuple[np.ndarray, np.ndarray]:
    """(u, α) of every CAV of the view (n_cav,) each: CTH following on the CAV's own leader view and lane keeping
    (module docstring). The controls every heuristic baseline drives with, and the base of the RL environment's
    residual actions. Only the CAV's own state and its knowledge enter (``view.leader``), never another vehicle's
    truth."""
    snap, rows = view.snapshot, view.cav_rows
    dyn = config.traffic.dynamics
    lead = view.leader
    u = cth_acceleration(lead.gap_m, snap.speed_mps[rows], lead.speed_mps, lead.accel_mps2,
                         snap.allowed_speed_mps[rows], config.safety, dyn, lead.accel_var_m2ps4)
    alpha = lane_keeping_steer(snap.lateral_offset_m[rows], view.heading_rel_rad, snap.speed_mps[rows],
                               config.safety, dyn)
    return u, alpha
