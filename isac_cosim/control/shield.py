"""The shielded residual of MODEL 14.2: how far a learned policy may move the controller's command.

A learned CAV policy acts as a residual Δ on the anticipative controller's acceleration u_ctrl (MODEL 7.4). Its
authority is asymmetric and bounded (Δ ∈ [−Δ⁻, Δ⁺]); a positive Δ is further bounded by a post-posed shield
(Alshiekh et al. 2018) that computes, in closed form (the 1-D projection of Dalal et al. 2018), the largest
acceleration u_safe for which every relevant vehicle j of MODEL 7.4 passes the RSS longitudinal safe-distance test
(Shalev-Shwartz et al. 2017):

    Δq_j − k·σ_j ≥ d_min(u) = ϑ ρ + ½ u ρ² + (ϑ + ρ u)²/(2 b) − ϑ_j²/(2 B),

with ϑ the CAV's speed, ρ the response time (``agents.shield_react_s``), b = |z_min| (the CAV brakes at its
braking capability after ρ), B = |z_emerg| (the other brakes at the tyre limit), Δq_j the estimated gap (for a
predicted cut-in, at its entry), σ_j its standard deviation and k = ``agents.shield_sigmas``. A stop line that
means stop (MODEL 7.4) is a standing vehicle with an exact gap. With x = ϑ + ρu the test is the quadratic
x²/(2b) + ½ρx + ½ρϑ − ϑ_j²/(2B) − G ≤ 0, G = Δq_j − kσ_j, so

    u_safe,j = (x* − ϑ)/ρ,  x* = b(−½ρ + √(¼ρ² + 2(G + ϑ_j²/(2B) − ½ρϑ)/b)),

and −∞ where the root is not real (no acceleration passes). The executed residual is Δ for Δ ≤ 0 and
min(Δ, max(0, min_j u_safe,j − u_ctrl)) for Δ > 0; the emergency rule of MODEL 7.4 overrides everything.

Everything here reads the CAV's own knowledge (``view.known`` / ``view.relative``, MODEL 7.3), never the truth.
Arrays (n,) per CAV, (P,) per known pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control.controller import relevance, signal_stop
from isac_cosim.sim.types import KnownVehicles, LongTermView, Observers, Relative


@dataclass(frozen=True)
class ResidualCommand:
    """The executed long-term command of n CAVs under a residual policy (MODEL 14.2), arrays (n,).

    u_mps2:        executed acceleration command
    u_ctrl_mps2:   the controller's command (the base)
    delta_mps2:    executed residual u − u_ctrl (0 under the emergency rule)
    bound_mps2:    the shield's bound on a positive Δ, in [0, Δ⁺]
    clipped:       the shield cut a positive Δ
    emergency:     the emergency rule fired (it overrides the residual)
    """

    u_mps2: np.ndarray
    u_ctrl_mps2: np.ndarray
    delta_mps2: np.ndarray
    bound_mps2: np.ndarray
    clipped: np.ndarray
    emergency: np.ndarray


def rss_max_accel(gap_m: np.ndarray, speed_mps: np.ndarray, other_speed_mps: np.ndarray, react_s: float,
                  brake_mps2: float, other_brake_mps2: float) -> np.ndarray:
    """The largest acceleration u (P,) for which the RSS safe distance d_min(u) ≤ ``gap_m`` (module docstring);
    −inf where none does. ``gap_m`` is already reduced by its uncertainty."""
    v = np.asarray(speed_mps, float)
    rho, b = float(react_s), float(brake_mps2)
    c = np.asarray(gap_m, float) + np.maximum(np.asarray(other_speed_mps, float), 0.0) ** 2 / (2.0 * other_brake_mps2) \
        - 0.5 * rho * v
    disc = 0.25 * rho * rho + 2.0 * c / b
    with np.errstate(invalid="ignore"):
        x = b * (-0.5 * rho + np.sqrt(disc))
    return np.where(disc >= 0.0, (x - v) / rho, -np.inf)


def rss_min_distance_m(accel_mps2: np.ndarray, speed_mps: np.ndarray, other_speed_mps: np.ndarray, react_s: float,
                       brake_mps2: float, other_brake_mps2: float) -> np.ndarray:
    """d_min(u) of the RSS test (module docstring), (P,): the reference the closed form inverts."""
    v, u, rho = np.asarray(speed_mps, float), np.asarray(accel_mps2, float), float(react_s)
    vf = np.maximum(np.asarray(other_speed_mps, float), 0.0)
    return v * rho + 0.5 * u * rho**2 + (v + rho * u) ** 2 / (2.0 * brake_mps2) - vf**2 / (2.0 * other_brake_mps2)


def rss_accel_bound(known: KnownVehicles, rel: Relative, obs: Observers, signal_gap_m: np.ndarray,
                    signal_stop: np.ndarray, config: Config) -> np.ndarray:
    """min over the relevant vehicles of MODEL 7.4 (and a stop line that means stop) of u_safe,j, per CAV (n,);
    +inf where no constraint applies. ``known``/``rel``/``obs``: the CAVs' own knowledge (P pairs, n CAVs);
    ``signal_gap_m`` (n,) distance to the next stop line (inf: none), ``signal_stop`` (n,) its signal means stop."""
    agents, dyn = config.agents, config.traffic.dynamics
    n = obs.speed_mps.size
    out = np.full(n, np.inf)
    brake, other = abs(dyn.accel_min_mps2), abs(dyn.emergency_accel_mps2)
    r = relevance(known, rel, obs, config.safety, config.control)
    sel = np.flatnonzero(r.relevant)
    if sel.size:
        c = known.cav[sel]
        gap = r.gap_m[sel] - agents.shield_sigmas * np.sqrt(np.maximum(rel.gap_var_m2[sel], 0.0))
        u = rss_max_accel(gap, obs.speed_mps[c], rel.speed_mps[sel], agents.shield_react_s, brake, other)
        np.minimum.at(out, c, u)
    if config.control.stop_at_signals and n:
        stop = np.asarray(signal_stop, bool) & np.isfinite(signal_gap_m)
        if stop.any():
            u = rss_max_accel(np.asarray(signal_gap_m)[stop], obs.speed_mps[stop], np.zeros(int(stop.sum())),
                              agents.shield_react_s, brake, other)
            out[stop] = np.minimum(out[stop], u)
    return out


def safe_accel_bound(view: LongTermView, config: Config) -> np.ndarray:
    """:func:`rss_accel_bound` of the view's CAVs (n,), on their own knowledge."""
    snap, rows = view.snapshot, view.cav_rows
    dist = snap.tls_distance_m[rows]
    stop = signal_stop(snap.tls_state[rows], dist, snap.speed_mps[rows], config.safety)
    return rss_accel_bound(view.known, view.relative, view.observers, dist, stop, config)


def shielded_command(bound_u_mps2: np.ndarray, u_ctrl_mps2: np.ndarray, emergency: np.ndarray, action: np.ndarray,
                     config: Config) -> ResidualCommand:
    """The executed command of n CAVs (module docstring) given the shield's acceleration bound (n,) (``inf``: none),
    the controller's command and emergency flag (n,) and the residual actions (n,) in [−1, 1]."""
    agents, dyn = config.agents, config.traffic.dynamics
    a = np.clip(np.asarray(action, float), -1.0, 1.0)
    u_ctrl = np.asarray(u_ctrl_mps2, float)
    delta = np.where(a >= 0.0, a * agents.residual_up_mps2, a * agents.residual_down_mps2)
    if agents.shield:
        bound = np.clip(np.asarray(bound_u_mps2, float) - u_ctrl, 0.0, agents.residual_up_mps2)
    else:
        bound = np.full(u_ctrl.shape, agents.residual_up_mps2)
    clipped = delta > bound
    delta = np.minimum(delta, bound)
    u = np.clip(u_ctrl + delta, dyn.accel_min_mps2, dyn.accel_max_mps2)
    emergency = np.asarray(emergency, bool)
    u = np.where(emergency, u_ctrl, u)
    executed = np.where(emergency, 0.0, u - u_ctrl)
    return ResidualCommand(u, u_ctrl, executed, bound, clipped & ~emergency, emergency)


def shield_bound(view: LongTermView, config: Config) -> np.ndarray:
    """The bound (n,) of the view's CAVs that :func:`shielded_command` takes: :func:`safe_accel_bound`, or ``inf``
    with ``agents.shield: false``. Computed once per long-term slot (``env/core.py``)."""
    return safe_accel_bound(view, config) if config.agents.shield else np.full(view.cav_rows.size, np.inf)


def steer_residual_bound_rad(speed_mps: np.ndarray, config: Config) -> np.ndarray:
    """Per-CAV bound α_res (n,) of a steering residual: with lane keeping (natural frequency ω) a steady α holds an
    offset of about α·ϑ²/(D_v·ω²), so α_res = offset_max·D_v·ω²/ϑ² (ϑ ≥ 1 m/s), capped at α_max (MODEL 14.2)."""
    dyn, w = config.traffic.dynamics, config.control.lane_keep_omega_rps
    v = np.maximum(np.asarray(speed_mps, float), 1.0)
    return np.minimum(config.agents.steer_offset_max_m * dyn.length_m * w * w / v**2, dyn.steer_max_rad)


__all__ = ["ResidualCommand", "rss_accel_bound", "rss_max_accel", "rss_min_distance_m", "safe_accel_bound",
           "shield_bound", "shielded_command", "steer_residual_bound_rad"]
