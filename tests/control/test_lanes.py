"""Lateral decisions of MODEL 7.4a on hand-made scenes: the route's lane choice, MOBIL gap acceptance on the CAV's
knowledge (accept a safe gap, reject a gap whose follower closes fast, reject a gap the CAV cannot see behind), the
stop before a lane end and the lane-change steering."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from isac_cosim.config import CAV_NAVIGATION, load_config
from isac_cosim.control.lanes import (
    gap_check,
    idm_deceleration,
    lane_change_steer,
    lane_decisions,
    lane_plan,
)
from isac_cosim.sim.perception import relative_to
from isac_cosim.sim.types import KnownVehicles, Observers

CFG = load_config(None, list(CAV_NAVIGATION))
LANE_W = 3.2
LEN = 4.5


def own(speed=10.0, offset=0.0):
    return Observers(np.zeros((1, 2)), np.zeros(1), np.full(1, offset), np.full(1, LANE_W), np.full(1, LEN),
                     np.full(1, speed))


def known(*vehicles, pos_var=0.0):
    """Tracks of one CAV at the origin heading +x: (x of the centre, y, vx)."""
    v = np.array(vehicles, float).reshape(-1, 3)
    n = v.shape[0]
    x = np.zeros((n, 6))
    x[:, 0], x[:, 1], x[:, 2] = v[:, 0], v[:, 1], v[:, 2]
    p = np.zeros((n, 6, 6))
    p[:, 0, 0] = p[:, 1, 1] = pos_var
    return KnownVehicles(np.zeros(n, np.int64), np.arange(n), x, p, np.full(n, LEN), np.full(n, 1.8),
                         np.ones(n, np.int8), np.zeros(n))


def check(kv, speed=10.0, cfg=CFG, direction=1):
    obs = own(speed)
    return gap_check(kv, relative_to(kv, obs), obs, np.array([direction]), np.array([13.9]), cfg)


def test_lane_plan_wants_the_lanes_that_continue_the_route():
    cont = np.array([[100.0, np.inf, np.inf, np.nan],   # lane 0 ends its route in 100 m: change left
                     [np.inf, np.inf, 50.0, np.nan],    # in lane 1, already fine
                     [-np.inf, 300.0, 900.0, np.nan]])  # lane 0 not allowed; wants lane 2, two changes
    plan = lane_plan(cont, np.array([0, 1, 0]), CFG)
    assert plan.need.tolist() == [True, False, True]
    assert plan.direction.tolist() == [1, 0, 1]
    assert plan.n_changes.tolist() == [1, 0, 2]
    assert plan.distance_m[0] == 100.0 and plan.distance_m[2] == 0.0
    assert plan.urgency[0] == pytest.approx(1.0 - (100.0 - 40.0) / 200.0)
    assert plan.urgency[1] == 0.0 and plan.urgency[2] == 1.0
    assert not lane_plan(np.zeros((2, 0)), np.array([0, 0]), CFG).need.any()


def test_accepts_a_safe_gap():
    # follower 40 m behind and leader 40 m ahead in the left lane, both at the CAV's speed
    kv = known((-(40.0 + LEN), LANE_W, 10.0), (40.0 + LEN, LANE_W, 10.0))
    assert check(kv).safe[0]


def test_rejects_a_gap_whose_follower_closes_fast():
    kv = known((-(30.0 + LEN), LANE_W, 22.0))
    assert not check(kv).safe[0]
    assert check(known((-(30.0 + LEN), LANE_W, 10.0))).safe[0]


def test_rejects_a_gap_it_cannot_see_behind():
    blind = dataclasses.replace(CFG, perception=dataclasses.replace(CFG.perception, range_rear_m=0.0,
                                                                    range_side_m=0.0))
    assert check(known(), cfg=blind).visible_m[0] == 0.0
    assert not check(known(), cfg=blind).safe[0]
    assert check(known()).safe[0]  # the corner radars show 80 m of empty lane


def test_a_follower_in_its_own_lane_shadows_the_target_lane():
    # a van right behind in the CAV's lane hides the left lane beyond a few metres: the unseen part could hold a
    # fast vehicle, so the gap is refused, though nothing known is in the target lane
    kv = known((-(2.0 + LEN), 0.0, 10.0))
    res = check(kv, speed=5.0)
    assert res.visible_m[0] < 20.0
    assert not res.safe[0]


def test_rejects_alongside_and_uncertain_positions():
    assert not check(known((0.5, LANE_W, 10.0))).safe[0]
    # 12 m behind (bumper gap) is fine when known to ±0.2 m, not when the position is known to ±8 m
    assert check(known((-(12.0 + LEN), LANE_W, 10.0))).safe[0]
    assert not check(known((-(12.0 + LEN), LANE_W, 10.0), pos_var=64.0)).safe[0]


def test_idm_deceleration():
    assert idm_deceleration(np.array([17.0]), np.array([15.0]), np.array([15.0]), CFG)[0] == pytest.approx(0.0)
    assert idm_deceleration(np.array([0.0]), np.array([5.0]), np.array([5.0]), CFG)[0] == -np.inf


def test_stops_before_a_lane_end_and_slows_behind_the_target_gap():
    cont = np.array([[30.0, np.inf]])
    obs = own(speed=12.0)
    # a known car alongside-ahead in the target lane: refused, the CAV brakes for the lane end and the car
    kv = known((2.0, LANE_W, 12.0))
    dec = lane_decisions(kv, relative_to(kv, obs), obs, cont, np.array([0]), np.array([13.9]), CFG)
    assert dec.plan.need[0] and not dec.accepted[0] and not dec.changing[0]
    assert dec.u_limit_mps2[0] < -2.0 and dec.target_offset_m[0] == 0.0
    # empty target lane: it changes (steers left) and is still bounded by the lane end until it has left the lane
    kv = known()
    dec = lane_decisions(kv, relative_to(kv, obs), obs, cont, np.array([0]), np.array([13.9]), CFG)
    assert dec.accepted[0] and dec.target_offset_m[0] == pytest.approx(LANE_W)
    far = lane_decisions(kv, relative_to(kv, obs), obs, np.array([[800.0, np.inf]]), np.array([0]),
                         np.array([13.9]), CFG)
    assert far.u_limit_mps2[0] > 5.0  # far from the lane end: no braking


def test_lane_change_steer_bounds_the_lateral_speed():
    alpha = lane_change_steer(np.zeros(1), np.full(1, LANE_W), np.zeros(1), np.full(1, 10.0), CFG)
    assert alpha[0] > 0  # toward the left lane
    # at the speed bound already: no further lateral acceleration
    psi = CFG.control.lane_change_lat_speed_mps / 10.0
    alpha = lane_change_steer(np.zeros(1), np.full(1, LANE_W), np.full(1, psi), np.full(1, 10.0), CFG)
    assert alpha[0] == pytest.approx(0.0, abs=1e-12)


def test_rejects_a_gap_a_vehicle_two_lanes_over_is_moving_into():
    # alongside, two lanes to the left: not in the target lane, unless it moves right into it (both would merge
    # into the same lane)
    still = known((0.0, 2 * LANE_W, 10.0))
    assert check(still).safe[0]
    moving = known((0.0, 2 * LANE_W, 10.0))
    x = moving.x.copy()
    x[0, 3] = -1.5
    assert not check(dataclasses.replace(moving, x=x)).safe[0]
