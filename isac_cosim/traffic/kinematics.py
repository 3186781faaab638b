"""CAV dynamics (MODEL 7): kinematic bicycle with first-order actuation lag, integrated over short-term slots.

    ẋ = ϑ cos ψ,  ẏ = ϑ sin ψ,  ϑ̇ = z,  ψ̇ = ϑ tan(α) / D_v,  ż = (u − z) / ξ

The model is written in the lane frame: x runs along the lane, y is the lateral offset from the lane centre and
ψ the heading relative to the lane. The command (u, α) is held for one long-term slot Δ; the state is integrated
over its T short-term slots δ = Δ/T: exactly for (ϑ, z, ψ), with Simpson's rule for the position. Bounds
(MODEL 7): u and z in [accel_min, accel_max], |α| ≤ α_max, 0 ≤ ϑ cos ψ ≤ speed_max.

How the motion reaches SUMO (``traffic/sumo.py``): the longitudinal speed at the end of the slot, ϑ cos ψ, is
applied with ``vehicle.setSpeed`` and the lateral displacement with ``vehicle.changeSublane`` (SUMO's sublane
model). ``setSpeed`` keeps SUMO in charge of the position update, so HDVs see the CAV where SUMO put it and react
to it through their own car-following and lane-change models; SUMO's safety layer (speed-mode bits) may still
cap the speed, which is why the snapshot records the acceleration SUMO realised. ``setAcceleration`` would hide
the lag state from SUMO's planner for the same result, and ``moveToXY`` costs a map matching per vehicle and step
and breaks SUMO's own leader bookkeeping. With SUMO's default Euler position update the realised displacement is
ϑ_end·Δ instead of ∫ϑ dt, a difference of at most ½·Δ·|Δϑ| over the slot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.config import DynamicsConfig


@dataclass(frozen=True)
class KinematicState:
    """Lane-frame state of n CAVs; every array has shape (n,), float64."""

    x_m: np.ndarray
    y_m: np.ndarray
    psi_rad: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """States at the end of each short-term slot: every array has shape (T, n)."""

    x_m: np.ndarray
    y_m: np.ndarray
    psi_rad: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray

    def final(self) -> KinematicState:
        """The state at the end of the last short-term slot (arrays (n,))."""
        return KinematicState(self.x_m[-1], self.y_m[-1], self.psi_rad[-1], self.speed_mps[-1], self.accel_mps2[-1])


def clip_controls(u_mps2: np.ndarray, alpha_rad: np.ndarray, dyn: DynamicsConfig,
                  emergency: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Project commands onto MODEL 7.1's bounds: u ∈ [accel_min, accel_max], or down to ``emergency_accel_mps2``
    where ``emergency`` (n,) is set (the rule of MODEL 7.4); |α| ≤ α_max. Shapes (n,)."""
    low = dyn.accel_min_mps2 if emergency is None else np.where(emergency, dyn.emergency_accel_mps2, dyn.accel_min_mps2)
    return (np.clip(u_mps2, low, dyn.accel_max_mps2), np.clip(alpha_rad, -dyn.steer_max_rad, dyn.steer_max_rad))


def _speed_and_integral(speed: np.ndarray, accel: np.ndarray, u: np.ndarray, tau_s: float | np.ndarray, lag_s: float
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact solution of ϑ̇ = z, ż = (u − z)/ξ after τ: (ϑ(τ), z(τ), ∫₀^τ ϑ dt)."""
    e = np.exp(-tau_s / lag_s)
    dz = accel - u
    z = u + dz * e
    v = speed + u * tau_s + dz * lag_s * (1.0 - e)
    dist = speed * tau_s + 0.5 * u * tau_s**2 + dz * lag_s * (tau_s - lag_s * (1.0 - e))
    return v, z, dist


def integrate(start: KinematicState, u_mps2: np.ndarray, alpha_rad: np.ndarray, slot_s: float, n_short: int,
              dyn: DynamicsConfig, emergency: np.ndarray | None = None) -> Trajectory:
    """Integrate MODEL 7 for one long-term slot of ``n_short`` short-term slots of ``slot_s``/``n_short`` each.

    ``u_mps2`` and ``alpha_rad`` (n,) are clipped to their bounds and held constant. The longitudinal part
    (ϑ, z) is linear and integrated exactly, and so is the heading ψ (ψ̇ ∝ ϑ); the position ∫ϑ(cos ψ, sin ψ) dt
    uses Simpson's rule on the exact ϑ and ψ. The speed bounds are applied at the end of each short-term slot.
    Returns the state at the end of every short-term slot, shape (T, n) per quantity.
    """
    u, alpha = clip_controls(np.asarray(u_mps2, float), np.asarray(alpha_rad, float), dyn, emergency)
    k = np.tan(alpha) / dyn.length_m
    h = slot_s / n_short
    x = np.asarray(start.x_m, float).copy()
    y = np.asarray(start.y_m, float).copy()
    psi = np.asarray(start.psi_rad, float).copy()
    speed = np.asarray(start.speed_mps, float).copy()
    accel = np.clip(np.asarray(start.accel_mps2, float), min(dyn.emergency_accel_mps2, dyn.accel_min_mps2),
                    dyn.accel_max_mps2)
    out = np.empty((5, n_short) + x.shape)
    for t in range(n_short):
        v_mid, _, s_mid = _speed_and_integral(speed, accel, u, 0.5 * h, dyn.lag_s)
        v_end, z_end, s_end = _speed_and_integral(speed, accel, u, h, dyn.lag_s)
        psi_mid = psi + k * s_mid
        psi_end = psi + k * s_end
        x = x + h / 6.0 * (speed * np.cos(psi) + 4.0 * v_mid * np.cos(psi_mid) + v_end * np.cos(psi_end))
        y = y + h / 6.0 * (speed * np.sin(psi) + 4.0 * v_mid * np.sin(psi_mid) + v_end * np.sin(psi_end))
        psi = psi_end
        speed = np.clip(v_end, 0.0, dyn.speed_max_mps / np.maximum(np.cos(psi), 1e-6))
        accel = z_end
        out[:, t] = (x, y, psi, speed, accel)
    return Trajectory(*out)


class CavDynamics:
    """The actuation-lag and heading state of every CAV, keyed by SUMO id (MODEL 7).

    SUMO owns position and speed; this object owns what SUMO does not model: the lagged acceleration z and the
    heading ψ relative to the lane. Each long-term slot, :meth:`advance` starts from SUMO's realised speed and
    lateral offset, integrates the held command, and returns the target longitudinal speed and lateral shift for
    SUMO.
    """

    def __init__(self, dyn: DynamicsConfig) -> None:
        self.dyn = dyn
        self._accel: dict[str, float] = {}
        self._psi: dict[str, float] = {}

    def forget(self, vehicle_ids: list[str] | tuple[str, ...]) -> None:
        """Drop the held acceleration and heading of these CAVs (they left the network)."""
        for vid in vehicle_ids:
            self._accel.pop(vid, None)
            self._psi.pop(vid, None)

    def heading_of(self, vehicle_ids: list[str]) -> np.ndarray:
        """ψ, heading relative to the lane (n,); 0 for vehicles not seen yet."""
        return np.fromiter((self._psi.get(v, 0.0) for v in vehicle_ids), float, len(vehicle_ids))

    def state_of(self, vehicle_ids: list[str], speed_mps: np.ndarray, lateral_offset_m: np.ndarray,
                 realised_accel_mps2: np.ndarray) -> KinematicState:
        """Lane-frame start state; vehicles seen for the first time start with ψ = 0 and z = SUMO's accel."""
        n = len(vehicle_ids)
        accel = np.fromiter((self._accel.get(v, np.nan) for v in vehicle_ids), float, n)
        accel = np.where(np.isnan(accel), realised_accel_mps2, accel)
        psi = np.fromiter((self._psi.get(v, 0.0) for v in vehicle_ids), float, n)
        speed = np.asarray(speed_mps, float) / np.maximum(np.cos(psi), 1e-6)
        return KinematicState(np.zeros(n), np.asarray(lateral_offset_m, float), psi, speed, accel)

    def advance(self, vehicle_ids: list[str], speed_mps: np.ndarray, lateral_offset_m: np.ndarray,
                realised_accel_mps2: np.ndarray, u_mps2: np.ndarray, alpha_rad: np.ndarray, slot_s: float,
                n_short: int, emergency: np.ndarray | None = None) -> tuple[Trajectory, np.ndarray, np.ndarray]:
        """Integrate one long-term slot. Returns (trajectory (T, n), target speed (n,), lateral shift (n,))."""
        start = self.state_of(vehicle_ids, speed_mps, lateral_offset_m, realised_accel_mps2)
        traj = integrate(start, u_mps2, alpha_rad, slot_s, n_short, self.dyn, emergency)
        end = traj.final()
        self._accel.update(zip(vehicle_ids, end.accel_mps2.tolist()))
        self._psi.update(zip(vehicle_ids, end.psi_rad.tolist()))
        return traj, end.speed_mps * np.cos(end.psi_rad), end.y_m - start.y_m
