"""The anticipative controller of MODEL 7.4 on hand-made scenes (MODEL 10): cut-ins, the second vehicle ahead, the
emergency rule, signals."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.config import load_config
from isac_cosim.control.controller import anticipative_acceleration, relevance
from isac_cosim.sim.perception import relative_to
from isac_cosim.sim.types import KnownVehicles, Observers

CFG = load_config()
LANE_W = 3.5


def own(speed=12.0, free=14.0):
    return Observers(np.zeros((1, 2)), np.zeros(1), np.zeros(1), np.full(1, LANE_W), np.full(1, 4.5),
                     np.full(1, speed)), np.full(1, free)


def known(*vehicles):
    """Tracks of one CAV at the origin heading +x: (x of the centre, y, vx, vy, ax, length, accel variance)."""
    v = np.array(vehicles, float).reshape(-1, 7)
    n = v.shape[0]
    x = np.zeros((n, 6))
    x[:, 0], x[:, 1], x[:, 2], x[:, 3], x[:, 4] = v[:, 0], v[:, 1], v[:, 2], v[:, 3], v[:, 4]
    p = np.zeros((n, 6, 6))
    p[:, 4, 4] = v[:, 6]
    return KnownVehicles(np.zeros(n, np.int64), np.arange(n), x, p, v[:, 5], np.full(n, 1.8), np.ones(n, np.int8),
                         np.zeros(n))


def control(kv, speed=12.0, signal=(np.inf, False)):
    obs, free = own(speed)
    u, emergency = anticipative_acceleration(kv, relative_to(kv, obs), obs, free, np.array([signal[0]]),
                                             np.array([signal[1]]), CFG)
    return u[0], emergency[0]


def test_a_predicted_cut_in_lowers_u_before_the_vehicle_enters():
    """An HDV in the adjacent lane 10 m ahead at the CAV's speed: drifting in at 1 m/s it enters within H_cut, and
    the CAV backs off while the HDV is still entirely in its own lane; not moving, it is ignored."""
    steady = known((16.0, LANE_W, 12.0, 0.0, 0.0, 4.5, 0.0))
    cutting = known((16.0, LANE_W, 12.0, -1.0, 0.0, 4.5, 0.0))
    u_steady, _ = control(steady)
    u_cut, emergency = control(cutting)
    obs, _ = own()
    rel = relative_to(cutting, obs)
    r = relevance(cutting, rel, obs, CFG.safety, CFG.control)
    assert r.cutin[0] and 0 < r.entry_s[0] < CFG.control.cutin_horizon_s
    assert abs(rel.lane_offset_m[0]) - 0.9 > LANE_W / 2, "not in the lane yet"
    assert u_cut < u_steady - 1.0 and not emergency
    assert u_steady == pytest.approx(min(CFG.control.cruise_gain * 2.0, CFG.traffic.dynamics.accel_max_mps2))


def test_the_second_vehicle_ahead_braking_hard_lowers_u_before_the_first_reacts():
    """Both vehicles ahead at their desired gaps (14 m and 2·14 + 4.5 m at 12 m/s): the first neither brakes nor is
    slower, but the second brakes at 6 m/s²."""
    first = (18.5, 0.0, 12.0, 0.0, 0.0, 4.5, 0.0)
    calm = known(first, (37.0, 0.0, 12.0, 0.0, 0.0, 4.5, 0.0))
    braking = known(first, (37.0, 0.0, 12.0, 0.0, -6.0, 4.5, 0.0))
    u_calm, _ = control(calm)
    u_brake, _ = control(braking)
    assert u_calm == pytest.approx(0.0, abs=1e-9)
    assert u_brake == pytest.approx(CFG.control.gain_accel * -6.0)
    obs, _ = own()
    r = relevance(braking, relative_to(braking, obs), obs, CFG.safety, CFG.control)
    assert r.rank.tolist() == [1, 2]
    d1 = CFG.safety.standstill_gap_m + CFG.safety.time_headway_s * 12.0
    assert r.desired_m[1] == pytest.approx(2 * d1 + 4.5), "k·(d_0 + T_v ϑ) + the length in between"


def test_an_uncertain_acceleration_is_shrunk():
    exact = known((30.0, 0.0, 12.0, 0.0, -3.0, 4.5, 0.0), )
    vague = known((30.0, 0.0, 12.0, 0.0, -3.0, 4.5, 3.0))
    u_exact, _ = control(exact)
    u_vague, _ = control(vague)
    base, _ = control(known((30.0, 0.0, 12.0, 0.0, 0.0, 4.5, 0.0)))
    assert u_vague - base == pytest.approx((u_exact - base) / 4.0), "â = a/(1 + var)"


def test_the_emergency_rule_brakes_at_the_tyre_limit():
    """Closing at 8 m/s on a vehicle 12 m ahead: TTC 1.5 s < 0.3 + 12/8 s."""
    u, emergency = control(known((18.5, 0.0, 4.0, 0.0, 0.0, 4.5, 0.0)))
    assert emergency and u == CFG.traffic.dynamics.emergency_accel_mps2
    u, emergency = control(known((30.0, 0.0, 4.0, 0.0, 0.0, 4.5, 0.0)))
    assert not emergency and CFG.traffic.dynamics.accel_min_mps2 <= u < 0, "TTC 3.2 s: a firm, ordinary brake"


def test_a_red_light_is_a_stopped_vehicle_at_its_stop_line():
    free, _ = control(known())
    red, _ = control(known(), signal=(25.0, True))
    green, _ = control(known(), signal=(25.0, False))
    assert green == free and red < 0
    expected = (CFG.control.gain_gap * (25.0 - CFG.safety.standstill_gap_m - CFG.safety.time_headway_s * 12.0)
                - CFG.control.gain_speed * 12.0)
    assert red == pytest.approx(max(expected, CFG.traffic.dynamics.accel_min_mps2))


def test_vehicles_behind_and_far_adjacent_ones_are_not_relevant():
    kv = known((-20.0, 0.0, 20.0, 0.0, 0.0, 4.5, 0.0), (30.0, 2 * LANE_W, 12.0, -1.0, 0.0, 4.5, 0.0))
    obs, _ = own()
    r = relevance(kv, relative_to(kv, obs), obs, CFG.safety, CFG.control)
    assert not r.relevant.any()
