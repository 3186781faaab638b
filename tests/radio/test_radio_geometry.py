"""Pair geometry, the (d, u) → (s, q) map and its Jacobian (MODEL 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.errors import NumericalError
from isac_cosim.radio.geometry import (
    SlotGeometry,
    pair_geometry,
    perpendicular_offset,
    position_covariance,
    position_gradients,
    position_jacobian,
    position_xy,
)


def test_distance_direction_cosine_and_closing_speed() -> None:
    """d is 3-D (mast height counts), u = cos θ from the axis (not atan2), v_r > 0 when approaching."""
    geom = SlotGeometry([[10.0, 0.0, 15.0]], [[0.0, 1.0, 0.0]], [[13.0, 4.0, 1.5], [10.0, -5.0, 15.0]],
                        [[0.0, -2.0, 0.0], [0.0, -3.0, 0.0]], [True, False])
    pg = pair_geometry(geom)
    d0 = math.sqrt(3**2 + 4**2 + 13.5**2)
    assert pg.d_m[0, 0] == pytest.approx(d0, rel=1e-15)
    assert pg.u[0, 0] == pytest.approx(4.0 / d0, rel=1e-15)
    assert pg.v_r_mps[0, 0] == pytest.approx(8.0 / d0, rel=1e-15)
    assert pg.u[0, 1] == pytest.approx(-1.0) and pg.v_r_mps[0, 1] == pytest.approx(-3.0)


def test_zero_distance_and_non_finite_inputs_name_the_vehicle() -> None:
    with pytest.raises(NumericalError, match="vehicle index 1: at distance 0"):
        pair_geometry(SlotGeometry([[0.0, 0, 15]], [[1.0, 0, 0]], [[1.0, 0, 1.5], [0.0, 0, 15]],
                                   np.zeros((2, 3)), [True, True]))
    with pytest.raises(NumericalError, match=r"vehicle index 2: non-finite veh_pos_m"):
        SlotGeometry([[0.0, 0, 15]], [[1.0, 0, 0]], [[1.0, 0, 1.5], [2, 0, 1.5], [np.nan, 0, 1.5]],
                     np.zeros((3, 3)), [True] * 3)
    with pytest.raises(NumericalError, match=r"vehicle index 0: non-finite veh_vel_mps"):
        SlotGeometry([[0.0, 0, 15]], [[1.0, 0, 0]], [[1.0, 0, 1.5]], [[np.inf, 0, 0]], [True])
    with pytest.raises(ValueError, match="rsu_axis"):
        SlotGeometry([[0.0, 0, 15]], [[1.0, 0, 0.1]], [[1.0, 0, 1.5]], [[0.0, 0, 0]], [True])


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_position_from_true_range_and_cosine_is_exact(side: float) -> None:
    """p_r + d·u·e + side·√(d²(1−u²) − Δz²)·n reproduces the vehicle's xy on either side of the axis."""
    axis = np.array([[math.cos(0.4), math.sin(0.4), 0.0]])
    rsu = np.array([[50.0, -20.0, 15.0]])
    s, q, dz = 37.0, side * 9.0, -13.5
    normal = np.array([-axis[0, 1], axis[0, 0], 0.0])
    veh = rsu[0] + s * axis[0] + q * normal + [0.0, 0.0, dz]
    pg = pair_geometry(SlotGeometry(rsu, axis, [veh], [[0.0, 0, 0]], [True]))
    xy = position_xy(pg.d_m[0], pg.u[0], np.array([dz]), np.array([side]), rsu[:, :2], axis[:, :2])
    np.testing.assert_allclose(xy[0], veh[:2], rtol=0, atol=1e-10)
    assert perpendicular_offset(pg.d_m[0], pg.u[0], np.array([dz]))[0] == pytest.approx(9.0, rel=1e-12)


def test_jacobian_matches_finite_differences() -> None:
    """J = [[u, d], [d(1−u²)/q, −d²u/q]] is ∂(s, q)/∂(d, u) of s = d·u, q = √(d²(1−u²) − Δz²) (MODEL 2)."""
    d, u, dz = 80.0, 0.6, -13.5
    h = 1e-6

    def sq(dd: float, uu: float) -> np.ndarray:
        return np.array([dd * uu, math.sqrt(dd * dd * (1 - uu * uu) - dz * dz)])

    numeric = np.column_stack([(sq(d + h, u) - sq(d - h, u)) / (2 * h), (sq(d, u + h) - sq(d, u - h)) / (2 * h)])
    q = sq(d, u)[1]
    np.testing.assert_allclose(position_jacobian(np.array(d), np.array(u), np.array(q)), numeric, rtol=1e-7)


def test_information_form_inverts_the_jacobian_covariance() -> None:
    """∇d∇dᵀ/var_d + ∇u∇uᵀ/var_u == (W diag(var) Wᵀ)⁻¹, W = [e, n]·J: the two forms fusion may use (MODEL 2)."""
    rng = np.random.default_rng(0)
    n = 20
    ang = rng.uniform(0, 2 * np.pi, n)
    axis_xy = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    s, q, dz = rng.uniform(-80, 80, n), rng.uniform(2, 40, n) * rng.choice([-1, 1], n), -13.5
    normal = np.stack([-axis_xy[:, 1], axis_xy[:, 0]], axis=1)
    diff = s[:, None] * axis_xy + q[:, None] * normal
    d = np.sqrt(s * s + q * q + dz * dz)
    u = s / d
    var_d, var_u = rng.uniform(0.01, 4, n), rng.uniform(1e-7, 1e-4, n)
    cov = position_covariance(d, u, q, var_d, var_u, axis_xy)
    gd, gu = position_gradients(diff, d, u, axis_xy)
    info = (gd[:, :, None] * gd[:, None, :] / var_d[:, None, None]
            + gu[:, :, None] * gu[:, None, :] / var_u[:, None, None])
    np.testing.assert_allclose(info @ cov, np.broadcast_to(np.eye(2), (n, 2, 2)), atol=1e-8)
