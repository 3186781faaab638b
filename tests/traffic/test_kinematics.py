"""MODEL 7 kinematics against analytic solutions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.config import DynamicsConfig
from isac_cosim.traffic.kinematics import KinematicState, integrate

DYN = DynamicsConfig()


def start(n=1, speed=10.0, accel=0.0, psi=0.0, y=0.0):
    f = lambda v: np.full(n, float(v))  # noqa: E731
    return KinematicState(f(0), f(y), f(psi), f(speed), f(accel))


@pytest.mark.parametrize("u, z0", [(2.0, 0.0), (-2.5, 1.0), (4.0, -1.0)])
def test_constant_command_straight_line(u, z0):
    """ż = (u − z)/ξ ⇒ z = u + (z0 − u)e^{−t/ξ}; ϑ = ϑ0 + ut + (z0 − u)ξ(1 − e^{−t/ξ}); x = ∫ϑ."""
    xi, v0, T, slot = DYN.lag_s, 10.0, 10, 0.1
    traj = integrate(start(speed=v0, accel=z0), np.array([u]), np.array([0.0]), slot, T, DYN)
    t = np.arange(1, T + 1) * slot / T
    e = np.exp(-t / xi)
    z = u + (z0 - u) * e
    v = v0 + u * t + (z0 - u) * xi * (1 - e)
    x = v0 * t + 0.5 * u * t**2 + (z0 - u) * xi * (t - xi * (1 - e))
    np.testing.assert_allclose(traj.accel_mps2[:, 0], z, atol=1e-12)
    np.testing.assert_allclose(traj.speed_mps[:, 0], v, atol=1e-12)
    np.testing.assert_allclose(traj.x_m[:, 0], x, atol=1e-7)
    np.testing.assert_allclose(traj.y_m[:, 0], 0.0, atol=1e-12)


def test_constant_steering_at_constant_speed_is_a_circle():
    """u = z = 0, constant α: ψ = ϑ tan(α)/D · t, radius D/tan α."""
    alpha, v = 0.05, 12.0
    traj = integrate(start(speed=v), np.array([0.0]), np.array([alpha]), 0.1, 10, DYN)
    for _ in range(9):
        traj = integrate(traj.final(), np.array([0.0]), np.array([alpha]), 0.1, 10, DYN)
    t = 1.0
    rate = v * math.tan(alpha) / DYN.length_m
    radius = DYN.length_m / math.tan(alpha)
    end = traj.final()
    assert end.psi_rad[0] == pytest.approx(rate * t, rel=1e-9)
    assert end.x_m[0] == pytest.approx(radius * math.sin(rate * t), rel=1e-6)
    assert end.y_m[0] == pytest.approx(radius * (1 - math.cos(rate * t)), rel=1e-6)
    assert end.speed_mps[0] == pytest.approx(v)


def test_bounds_are_enforced():
    traj = integrate(start(n=3, speed=0.1), np.array([-50.0, 1.0, 1.0]), np.array([0.0, 9.0, -9.0]),
                     0.1, 10, DYN)
    end = traj.final()
    assert end.speed_mps[0] == 0.0, "no reversing"
    assert np.all(traj.accel_mps2 >= DYN.accel_min_mps2 - 1e-12) and np.all(traj.accel_mps2 <= DYN.accel_max_mps2)
    assert end.psi_rad[1] == pytest.approx(-end.psi_rad[2]), "steering clipped symmetrically to ±α_max"
    fast = integrate(start(speed=39.99), np.array([5.0]), np.array([0.0]), 0.1, 10, DYN).final()
    assert fast.speed_mps[0] <= DYN.speed_max_mps + 1e-12


def test_accel_command_above_bound_is_clipped():
    hard = integrate(start(speed=10.0), np.array([50.0]), np.array([0.0]), 0.1, 10, DYN).final()
    bound = integrate(start(speed=10.0), np.array([DYN.accel_max_mps2]), np.array([0.0]), 0.1, 10, DYN).final()
    assert hard.speed_mps[0] == bound.speed_mps[0]
