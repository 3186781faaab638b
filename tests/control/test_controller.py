"""The heuristic CAV control laws (MODEL 7, ``control/controller.py``) against their closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.config import load_config
from isac_cosim.control.controller import ACCEL_PRIOR_STD_MPS2, cth_acceleration, lane_keeping_steer

CFG = load_config()
SAFETY, CONTROL, DYN = CFG.safety, CFG.control, CFG.traffic.dynamics


def cth(gap, v, v_l, a_l, free, var=None):
    return cth_acceleration(np.atleast_1d(gap), np.atleast_1d(v), np.atleast_1d(v_l), np.atleast_1d(a_l),
                            np.atleast_1d(free), SAFETY, CONTROL, DYN, None if var is None else np.atleast_1d(var))


def test_equilibrium_at_the_desired_gap_and_the_leaders_speed():
    v = 12.0
    d = SAFETY.standstill_gap_m + SAFETY.time_headway_s * v
    assert cth(d, v, v, 0.0, v)[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("gap, v, v_l, a_l", [(20.0, 10.0, 8.0, -1.0), (15.0, 5.0, 6.0, 0.5), (30.0, 12.0, 12.0, 0.0)])
def test_following_term_is_the_cth_law(gap, v, v_l, a_l):
    e = gap - (SAFETY.standstill_gap_m + SAFETY.time_headway_s * v)
    law = CONTROL.gain_gap * e + CONTROL.gain_speed * (v_l - v) + CONTROL.gain_accel * a_l
    u = cth(gap, v, v_l, a_l, free=40.0)[0]
    assert u == pytest.approx(np.clip(min(law, CONTROL.cruise_gain * (40.0 - v)), DYN.accel_min_mps2,
                                      DYN.accel_max_mps2), abs=1e-12)


def test_no_leader_cruises_toward_the_free_speed_and_is_clipped():
    assert cth(np.nan, 10.0, np.nan, np.nan, 12.0)[0] == pytest.approx(CONTROL.cruise_gain * 2.0)
    assert cth(np.nan, 0.0, np.nan, np.nan, 30.0)[0] == DYN.accel_max_mps2
    assert cth(np.nan, 30.0, np.nan, np.nan, 10.0)[0] == DYN.accel_min_mps2
    unknown_free = cth(np.nan, 10.0, np.nan, np.nan, np.nan)[0]
    assert unknown_free == pytest.approx(min(CONTROL.cruise_gain * (DYN.speed_max_mps - 10.0), DYN.accel_max_mps2))


def test_an_uncertain_leader_acceleration_is_shrunk_by_its_bayes_factor():
    gap, v, a_l = 14.0, 10.0, -2.0
    base = cth(gap, v, v, 0.0, 40.0)[0]
    exact = cth(gap, v, v, a_l, 40.0, var=0.0)[0]
    assert exact - base == pytest.approx(CONTROL.gain_accel * a_l)
    var = 3.0
    shrunk = cth(gap, v, v, a_l, 40.0, var=var)[0]
    prior = ACCEL_PRIOR_STD_MPS2**2
    assert shrunk - base == pytest.approx(CONTROL.gain_accel * a_l * prior / (prior + var))
    assert cth(gap, v, v, a_l, 40.0, var=np.inf)[0] == pytest.approx(base), "no information, no feed-forward"
    assert cth(gap, v, v, np.nan, 40.0)[0] == pytest.approx(base), "unknown acceleration counts as 0"


def test_lane_keeping_is_a_critically_damped_loop():
    """Closed loop of the linearised lateral dynamics q̈ = ϑ²α/D_v with α from lane_keeping_steer:
    q(t) = (q₀ + (ω q₀ + q̇₀) t) e^{−ωt} (critically damped, no overshoot); small offsets keep α unclipped."""
    omega, v, length = CONTROL.lane_keep_omega_rps, 15.0, DYN.length_m
    q, psi, dt = 0.3, 0.0, 1e-3
    times = np.arange(0.0, 12.0, dt)
    traj = []
    for _ in times:
        traj.append(q)
        alpha = lane_keeping_steer(np.array([q]), np.array([psi]), np.array([v]), CONTROL, DYN)[0]
        assert abs(alpha) < DYN.steer_max_rad
        psi += v * alpha / length * dt  # ψ̇ = ϑ tan α / D ≈ ϑ α / D
        q += v * psi * dt  # q̇ = ϑ sin ψ ≈ ϑ ψ
    closed = (0.3 + omega * 0.3 * times) * np.exp(-omega * times)
    np.testing.assert_allclose(traj, closed, atol=2e-3)
    assert min(traj) > -1e-3, "no overshoot"


def test_steering_is_clipped_to_its_bound():
    alpha = lane_keeping_steer(np.array([50.0, -50.0]), np.zeros(2), np.array([2.0, 2.0]), CONTROL, DYN)
    np.testing.assert_array_equal(alpha, [-DYN.steer_max_rad, DYN.steer_max_rad])
