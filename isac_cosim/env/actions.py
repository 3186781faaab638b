"""The actions of the RL environment: residuals on a base policy's decisions (MODEL 14.2, 14.5).

* CAV, 2: (a₀, a₁). With ``agents.cav_action: residual`` (default) a₀ is the shielded residual of MODEL 14.2 on the
  base's acceleration (``control/shield.py``: Δ = a₀·Δ⁺ or a₀·Δ⁻, a positive Δ bounded by the RSS shield on the
  CAV's own knowledge, the emergency rule overriding) and a₁ a steering residual on lane keeping, used only with
  ``agents.steer_residual`` (bounded so that the steady offset stays within ``agents.steer_offset_max_m``); with
  ``direct`` (the paper's, unshielded, for comparison only) u ∈ [accel_min, accel_max] and α = a₁·α_max are affine
  maps. :func:`cav_controls` decodes them; what was executed, in action units, is what a replay buffer stores.
* RSU, 2·S: for each of its S observed vehicles (``env/pool.py``) a steering offset a·(1/M) in direction cosine
  around the base plan's direction (angle-MRT) and a per-RU power share 1 + min(a, 0) of P_r/K (a = 0: the base plan
  exactly); :func:`rsu_plan`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control.shield import ResidualCommand, shielded_command, steer_residual_bound_rad
from isac_cosim.env.pool import SERVED_SLOTS, Served
from isac_cosim.sim.types import Controls, LongTermView, RadioPlan

CAV_ACTION_DIM = 2
"""(a₀, a₁): the CAV's acceleration residual and steering residual (module docstring)."""
RSU_ACTION_DIM = 2 * SERVED_SLOTS
"""(offset, power) for each of the S served vehicles."""


@dataclass
class ResidualActivity:
    """Counters of the residual's activity over a run (MODEL 14.6): long-term CAV decisions of bound slots, the sum
    of |Δ| executed, the decisions where the shield cut a positive Δ and where the emergency rule overrode."""

    decisions: int = 0
    abs_delta_sum_mps2: float = 0.0
    shield_clipped: int = 0
    emergency: int = 0

    def add(self, cmd: ResidualCommand) -> None:
        """Count one long-term slot's decoded residuals (``env/actions.py``'s :class:`ResidualCommand` of the bound
        CAVs)."""
        self.decisions += int(cmd.delta_mps2.size)
        self.abs_delta_sum_mps2 += float(np.abs(cmd.delta_mps2).sum())
        self.shield_clipped += int(np.count_nonzero(cmd.clipped))
        self.emergency += int(np.count_nonzero(cmd.emergency))

    def summary(self) -> dict[str, float | int]:
        """The run metrics of MODEL 14.6: ``residual_decisions``, ``residual_mean_abs_mps2`` (mean |Δ| [m/s²]),
        ``shield_clip_rate`` and ``emergency_rate`` (shares of the decisions)."""
        n = max(self.decisions, 1)
        return {"residual_decisions": self.decisions, "residual_mean_abs_mps2": self.abs_delta_sum_mps2 / n,
                "shield_clip_rate": self.shield_clipped / n, "emergency_rate": self.emergency / n}


@dataclass(frozen=True)
class CavCommand:
    """The decoded CAV actions of one long-term slot.

    controls:  the controls of every CAV of the view (the base's, the bound CAVs' actions applied)
    executed:  (n_bound, 2) what was executed, in action units (the shielded residual; 0 where the emergency rule
               overrode), for the bound CAVs in view order
    risky:     (n_bound,) the emergency rule fired
    clipped:   (n_bound,) the shield cut the residual
    residual:  the shielded command of the bound CAVs (``agents.cav_action: residual``), else None
    """

    controls: Controls
    executed: np.ndarray
    risky: np.ndarray
    clipped: np.ndarray
    residual: ResidualCommand | None


def cav_controls(view: LongTermView, base: Controls, bound_u: np.ndarray, slot_of_view: np.ndarray,
                 action: np.ndarray, config: Config) -> CavCommand:
    """(u, α) of every CAV of ``view`` for the long-term slot: ``base``'s controls, with the actions (N, 2) of the
    CAVs bound to a slot (``slot_of_view`` (n_cav,), −1 where none) applied as the shielded residual
    (``bound_u`` (n_cav,): the shield's bounds, ``control.shield.shield_bound``) or instead of them (``direct``)."""
    agents, dyn = config.agents, config.traffic.dynamics
    u = np.array(base.u_mps2, float, copy=True)
    alpha = np.array(base.alpha_rad, float, copy=True)
    emergency = (np.zeros(u.size, bool) if base.emergency is None
                 else np.array(base.emergency, bool, copy=True))
    bound = slot_of_view >= 0
    a = action[slot_of_view[bound]]
    n_bound = int(np.count_nonzero(bound))
    executed = np.zeros((n_bound, CAV_ACTION_DIM))
    risky = np.zeros(n_bound, bool)
    clipped = np.zeros(n_bound, bool)
    cmd = None
    if agents.cav_action == "residual":
        cmd = shielded_command(bound_u[bound], u[bound], emergency[bound], a[:, 0], config)
        u[bound] = cmd.u_mps2
        executed[:, 0] = np.where(cmd.delta_mps2 >= 0, cmd.delta_mps2 / agents.residual_up_mps2,
                                  cmd.delta_mps2 / agents.residual_down_mps2)
        risky, clipped = cmd.emergency, cmd.clipped
        if agents.steer_residual:
            lim = steer_residual_bound_rad(view.snapshot.speed_mps[view.cav_rows[bound]], config)
            new = np.clip(alpha[bound] + a[:, 1] * lim, -dyn.steer_max_rad, dyn.steer_max_rad)
            executed[:, 1] = np.where(lim > 0, (new - alpha[bound]) / np.maximum(lim, 1e-12), 0.0)
            alpha[bound] = new
    else:
        u[bound] = dyn.accel_min_mps2 + (a[:, 0] + 1.0) * 0.5 * (dyn.accel_max_mps2 - dyn.accel_min_mps2)
        alpha[bound] = a[:, 1] * dyn.steer_max_rad
        emergency = emergency & ~bound
        executed = a
    controls = base if not bound.any() else Controls(u, alpha, base.subscribe, emergency, base.voi_bits)
    return CavCommand(controls, executed, risky, clipped, cmd)


def heuristic_cav_action(base: Controls, slot_of_view: np.ndarray, n_cav: int, config: Config) -> np.ndarray:
    """The CAV actions (N, 2) that reproduce ``base``: zeros with ``agents.cav_action: residual``; with ``direct``,
    the base controller's (u, α) in action units."""
    out = np.zeros((n_cav, CAV_ACTION_DIM), np.float32)
    if config.agents.cav_action == "residual":
        return out
    dyn = config.traffic.dynamics
    bound = slot_of_view >= 0
    span = dyn.accel_max_mps2 - dyn.accel_min_mps2
    a0 = 2.0 * (np.asarray(base.u_mps2)[bound] - dyn.accel_min_mps2) / span - 1.0
    a1 = np.asarray(base.alpha_rad)[bound] / max(dyn.steer_max_rad, 1e-12)
    out[slot_of_view[bound], 0] = np.clip(a0, -1.0, 1.0)
    out[slot_of_view[bound], 1] = np.clip(a1, -1.0, 1.0)
    return out


def rsu_plan(plan: RadioPlan, served: Served, rsu_action: np.ndarray, n_rsu: int, n_vehicles: int,
             n_antennas: int) -> RadioPlan:
    """The base ``plan`` with the RSU residuals ``rsu_action`` (R, 2·S) on the served vehicles (module docstring);
    unchanged where every residual is 0."""
    if not served.rows.size:
        return plan
    a = rsu_action.reshape(n_rsu, SERVED_SLOTS, 2)[served.owner, served.slot]
    if not a.any():
        return plan
    offset = (np.zeros((n_rsu, n_vehicles)) if plan.steer_offset_u is None
              else np.array(plan.steer_offset_u, float, copy=True))
    power = (np.ones((n_rsu, n_vehicles)) if plan.power_scale is None
             else np.array(plan.power_scale, float, copy=True))
    offset[served.owner, served.rows] += a[:, 0] / n_antennas
    power[served.owner, served.rows] *= 1.0 + np.minimum(a[:, 1], 0.0)
    return replace(plan, steer_offset_u=offset, power_scale=power)


def as_actions(group: str, action: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``action`` as float64 of ``shape``; ValueError for another shape or non-finite values."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{group} actions: expected shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{group} actions: non-finite values")
    return a


__all__ = ["CAV_ACTION_DIM", "CavCommand", "RSU_ACTION_DIM", "ResidualActivity", "as_actions", "cav_controls",
           "heuristic_cav_action", "rsu_plan"]
