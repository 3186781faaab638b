"""Geometry of one short-term slot: RSU–vehicle distance, direction cosine, radial speed (MODEL 2).

Per RSU r (element-0 position p_r, unit horizontal ULA axis e_r) and vehicle v (antenna position p_v):

* d_rv = ‖p_v − p_r‖ (3-D, the mast height matters);
* u_rv = e_rᵀ(p_v − p_r)/d_rv = cos θ_rv, θ ∈ [0, π] from the array axis;
* v_rv = −ṗ_vᵀ(p_v − p_r)/d_rv, the closing speed (> 0 when approaching).

With the horizontal normal n_r = ẑ × e_r, p_v − p_r = s·e_r + q·n_r + Δz·ẑ, where s = d·u and
|q| = √(d²(1−u²) − Δz²). A ULA measures u, i.e. a cone around its axis: the side of the axis (the sign of q)
is not observable. The radio layer resolves it with the true side (the sign of the true perpendicular offset),
which stands for the caller's map knowledge of which side of the array the road lies on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from isac_cosim.errors import NumericalError

_AXIS_TOL = 1e-9
_NORMAL_SIGN = np.array([-1.0, 1.0])
"""n_r = ẑ × e_r = (−e_y, e_x): the normal's xy is the axis' xy reversed times this."""


def _as_array(name: str, value: object, shape: tuple[int | None, ...], dtype: type = np.float64) -> np.ndarray:
    """``value`` as an array of ``dtype`` with the given shape (None: any length), else ValueError naming it."""
    arr: np.ndarray = np.asarray(value, dtype=dtype)
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
        want = "×".join("n" if s is None else str(s) for s in shape)
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    return arr


def first_bad_row(arr: np.ndarray) -> int:
    """Index of the first row of a (V, ...) float array holding a non-finite value, or −1."""
    ok = np.isfinite(arr)
    if ok.all():
        return -1
    rows = ~ok.reshape(ok.shape[0], -1).all(axis=1)
    return int(rows.nonzero()[0][0])


def check_vehicle_finite(name: str, arr: np.ndarray, vehicle_axis: int = 0) -> None:
    """Raise NumericalError naming the first vehicle index whose entries of ``arr`` are not finite."""
    if np.isfinite(arr).all():
        return
    moved = np.moveaxis(arr, vehicle_axis, 0)
    v = first_bad_row(moved)
    raise NumericalError(f"vehicle index {v}: non-finite {name} {moved[v].tolist()}")


@dataclass(frozen=True)
class SlotGeometry:
    """Positions and velocities of one short-term slot (MODEL 1, 2); arrays are converted to float64.

    rsu_pos_m:   (R, 3) float64, element-0 position of each RSU's ULA [m]
    rsu_axis:    (R, 3) float64, unit horizontal ULA axis e_r
    veh_pos_m:   (V, 3) float64, vehicle antenna position (z includes the antenna height) [m]
    veh_vel_mps: (V, 3) float64, vehicle velocity [m/s]
    is_cav:      (V,) bool, True for CAVs (decoders of downlink data), False for HDVs (sensing only)
    """

    rsu_pos_m: np.ndarray
    rsu_axis: np.ndarray
    veh_pos_m: np.ndarray
    veh_vel_mps: np.ndarray
    is_cav: np.ndarray

    def __post_init__(self) -> None:
        rsu = _as_array("rsu_pos_m", self.rsu_pos_m, (None, 3))
        axis = _as_array("rsu_axis", self.rsu_axis, (rsu.shape[0], 3))
        pos = _as_array("veh_pos_m", self.veh_pos_m, (None, 3))
        vel = _as_array("veh_vel_mps", self.veh_vel_mps, (pos.shape[0], 3))
        cav = _as_array("is_cav", self.is_cav, (pos.shape[0],), dtype=bool)
        if not np.isfinite(rsu.sum() + axis.sum()):
            raise ValueError("rsu_pos_m / rsu_axis: non-finite RSU geometry")
        if np.abs(axis[:, 2]).max(initial=0.0) > _AXIS_TOL or np.abs((axis * axis).sum(axis=1) - 1.0).max(
                initial=0.0) > 1e-6:
            raise ValueError("rsu_axis: every ULA axis must be a horizontal unit vector (MODEL 2)")
        if not np.isfinite(pos.sum() + vel.sum()):
            check_vehicle_finite("veh_pos_m", pos)
            check_vehicle_finite("veh_vel_mps", vel)
        object.__setattr__(self, "rsu_pos_m", rsu)
        object.__setattr__(self, "rsu_axis", axis)
        object.__setattr__(self, "veh_pos_m", pos)
        object.__setattr__(self, "veh_vel_mps", vel)
        object.__setattr__(self, "is_cav", cav)

    @classmethod
    def checked(cls, rsu_pos_m: np.ndarray, rsu_axis: np.ndarray, veh_pos_m: np.ndarray, veh_vel_mps: np.ndarray,
                is_cav: np.ndarray) -> SlotGeometry:
        """A SlotGeometry of arrays that already passed these checks, without checking again: float64 (R, 3),
        (R, 3), (V, 3), (V, 3) and bool (V,), e.g. rows of a checked geometry or a linear extrapolation of one
        (MODEL 1). The co-simulation checks its geometry once per long-term slot and builds every short-term
        slot's geometry this way."""
        geom = object.__new__(cls)
        object.__setattr__(geom, "rsu_pos_m", rsu_pos_m)
        object.__setattr__(geom, "rsu_axis", rsu_axis)
        object.__setattr__(geom, "veh_pos_m", veh_pos_m)
        object.__setattr__(geom, "veh_vel_mps", veh_vel_mps)
        object.__setattr__(geom, "is_cav", is_cav)
        return geom

    @property
    def n_rsus(self) -> int:
        """R, the number of RSUs (rows of ``rsu_pos_m``)."""
        return self.rsu_pos_m.shape[0]

    @property
    def n_vehicles(self) -> int:
        """V, the number of vehicles of the slot (rows of ``veh_pos_m``)."""
        return self.veh_pos_m.shape[0]


@dataclass(frozen=True)
class PairGeometry:
    """Every RSU–vehicle pair of a slot (MODEL 2); all arrays (R, V) float64.

    d_m:     3-D distance d_rv [m]
    u:       direction cosine u_rv = cos θ_rv
    v_r_mps: radial closing speed [m/s], > 0 when approaching
    """

    d_m: np.ndarray
    u: np.ndarray
    v_r_mps: np.ndarray


def distance_and_cosine(offset_m: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d = ‖Δ‖ and u = e_rᵀΔ/d (MODEL 2) for offsets Δ = p − p_r from an RSU's element 0.

    offset_m: (..., 3) float64; axis: (..., 3) unit horizontal ULA axes, broadcastable against it (e.g. offsets
    (R, n, 3) with axes (R, 1, 3) for every RSU–point pair, or (n, 3) with (n, 3) for one RSU per point).
    Returns (d_m, u), each of the broadcast shape without the last axis; u is clipped to [−1, 1] and d floored at
    1e-9 m in its division, so a point at the array gives u = 0. The one direction-cosine formula of the project:
    the slot geometry (:func:`pair_geometry`), the RSUs' steering at predicted positions and the RL environment's
    RSU observations use it.
    """
    d = np.sqrt(np.einsum("...i,...i->...", offset_m, offset_m))
    u = np.einsum("...i,...i->...", offset_m, axis) / np.maximum(d, 1e-9)
    return d, np.minimum(np.maximum(u, -1.0), 1.0)  # np.clip, without the cost of its wrapper


def pair_geometry(geom: SlotGeometry) -> PairGeometry:
    """d, u and v_r for all (R, V) pairs (MODEL 2). Raises NumericalError at zero distance.

    Computed once per geometry (kept with it: the two-pass procedures evaluate one geometry two or three times);
    like the geometry, treat the arrays as read-only."""
    cached = geom.__dict__.get("_pair_geometry")
    if cached is None:
        cached = geom.__dict__["_pair_geometry"] = _pair_geometry(geom)
    return cached


def _pair_geometry(geom: SlotGeometry) -> PairGeometry:
    rsu, axis, pos, vel = geom.rsu_pos_m, geom.rsu_axis, geom.veh_pos_m, geom.veh_vel_mps
    offset = pos[None, :, :] - rsu[:, None, :]
    d, u = distance_and_cosine(offset, axis[:, None, :])
    if not d.all():
        r, v = np.argwhere(d == 0.0)[0]
        raise NumericalError(f"vehicle index {v}: at distance 0 from RSU {r}")
    v_r = -np.einsum("rvi,vi->rv", offset, vel) / d
    return PairGeometry(d_m=d, u=u, v_r_mps=v_r)


def perpendicular_offset(d_m: np.ndarray, u: np.ndarray, dz_m: np.ndarray) -> np.ndarray:
    """|q| = √(d²(1−u²) − Δz²), clipped at 0 where noisy (d, u) make the radicand negative (MODEL 2)."""
    return np.sqrt(np.maximum(d_m * d_m * (1.0 - u * u) - dz_m * dz_m, 0.0))


def position_xy(d_m: np.ndarray, u: np.ndarray, dz_m: np.ndarray, side: np.ndarray, rsu_xy_m: np.ndarray,
                axis_xy: np.ndarray) -> np.ndarray:
    """Horizontal position p_r + s·e_r + side·|q|·n_r from (d, u) (MODEL 2).

    d_m, u, dz_m, side: (P,) float64 (side = ±1); rsu_xy_m, axis_xy: (P, 2). Returns (P, 2) float64.
    """
    q = side * perpendicular_offset(d_m, u, dz_m)
    return rsu_xy_m + (d_m * u)[:, None] * axis_xy + q[:, None] * (axis_xy[:, ::-1] * _NORMAL_SIGN)


def position_jacobian(d_m: np.ndarray, u: np.ndarray, q_m: np.ndarray) -> np.ndarray:
    """J = ∂(s, |q|)/∂(d, u) = [[u, d], [d(1−u²)/q, −d²u/q]] (MODEL 2); (..., 2, 2) float64, singular at q = 0."""
    q = np.abs(q_m)
    jac = np.empty(np.shape(d_m) + (2, 2))
    jac[..., 0, 0] = u
    jac[..., 0, 1] = d_m
    jac[..., 1, 0] = d_m * (1.0 - u * u) / q
    jac[..., 1, 1] = -d_m * d_m * u / q
    return jac


def position_covariance(d_m: np.ndarray, u: np.ndarray, q_m: np.ndarray, var_d_m2: np.ndarray, var_u: np.ndarray,
                        axis_xy: np.ndarray) -> np.ndarray:
    """World-frame xy covariance W·diag(var_d, var_u)·Wᵀ with W = [e_r, sign(q)·n_r]·J (MODEL 2, 6).

    d_m, u, q_m (signed perpendicular offset), var_d_m2, var_u: (P,); axis_xy: (P, 2). Returns (P, 2, 2).
    """
    jac = position_jacobian(d_m, u, q_m)
    side = np.where(q_m >= 0.0, 1.0, -1.0)
    frame = np.stack([axis_xy, side[:, None] * axis_xy[:, ::-1] * _NORMAL_SIGN], axis=-1)
    w = frame @ jac
    return w @ (np.stack([var_d_m2, var_u], axis=-1)[:, :, None] * np.swapaxes(w, 1, 2))


def position_gradients(diff_xy_m: np.ndarray, d_m: np.ndarray, u: np.ndarray, axis_xy: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """∇_xy d = Δ_xy/d and ∇_xy u = (e_r − u·∇_xy d)/d at the true position, each (P, 2) (MODEL 2).

    diff_xy_m = (p_v − p_r)_xy (P, 2). These are the rows of W⁻¹ = J⁻¹·[e_r, n_r]ᵀ, so the position information
    of a pair is ∇d ∇dᵀ/var_d + ∇u ∇uᵀ/var_u, the inverse of the MODEL 2 covariance (and finite at q = 0).
    """
    grad_d = diff_xy_m / d_m[:, None]
    grad_u = (axis_xy - u[:, None] * grad_d) / d_m[:, None]
    return grad_d, grad_u


def travel_cosine(offset_m: np.ndarray, heading_rad: np.ndarray) -> np.ndarray:
    """c = hᵀℓ between a vehicle's horizontal direction of travel h = (cos ψ, sin ψ, 0) and the unit line of sight
    ℓ = Δ/‖Δ‖ from an RSU (MODEL 2): its radial closing speed is −ϑ·c. offset_m (P, 3) = p_v − p_r, heading_rad
    (P,). Returns (P,)."""
    los = offset_m / np.linalg.norm(offset_m, axis=1, keepdims=True)
    return np.cos(heading_rad) * los[:, 0] + np.sin(heading_rad) * los[:, 1]
