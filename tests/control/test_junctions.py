"""Yielding at unsignalised junctions (MODEL 7.4b) on hand-made scenes, and the right-of-way table read from a
network file: yield to a known foe with the right of way, not to one that cannot reach the junction in time, first
come first served between equals, no stop once committed, the approach-speed bound of a yielding link, the brake
for a vehicle already crossing inside the junction."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from isac_cosim.config import CAV_NAVIGATION, load_config
from isac_cosim.control.junctions import junction_decisions
from isac_cosim.sim.types import KnownVehicles, Observers
from isac_cosim.traffic.junctions import FoeLane, JunctionMap

CFG = load_config(None, list(CAV_NAVIGATION))
LEN = 4.5
ROOT = Path(__file__).resolve().parents[2]

# the CAV drives +x toward its stop line at x = 0; the foe lane comes from the south (+y), its stop line at (8, -6)
FOE_END = (8.0, -6.0)


def table(prior=True, mutual=False, cross_m=15.0):
    return JunctionMap.from_links([(("in_0", "out"), cross_m, [FoeLane(FOE_END, (0.0, 1.0), 200.0, 3.2, prior,
                                                                       mutual)])])


def own(d_m, speed):
    """One CAV whose front is ``d_m`` before its stop line at x = 0, heading +x."""
    return Observers(np.array([[-d_m - 0.5 * LEN, 0.0]]), np.zeros(1), np.zeros(1), np.full(1, 3.2),
                     np.full(1, LEN), np.full(1, speed))


def foe(dist_m, speed, pos_var=0.0):
    """A known vehicle on the foe lane whose centre is ``dist_m`` before that lane's stop line, moving toward it."""
    x = np.zeros((1, 6))
    x[0, :2] = FOE_END[0], FOE_END[1] - dist_m
    x[0, 3] = speed
    p = np.zeros((1, 6, 6))
    p[0, 0, 0] = p[0, 1, 1] = pos_var
    return KnownVehicles(np.zeros(1, np.int64), np.arange(1), x, p, np.full(1, LEN), np.full(1, 1.8),
                         np.ones(1, np.int8), np.zeros(1))


def decide(known, d_m=20.0, speed=5.0, **kw):
    return junction_decisions(known, own(d_m, speed), np.array([0]), np.array([d_m]), table(**kw), CFG)


def test_yields_to_a_known_foe_with_the_right_of_way():
    near = decide(foe(30.0, 12.0))
    assert near.approaching[0] and near.yielding[0]
    assert near.u_limit_mps2[0] < decide(KnownVehicles.empty()).u_limit_mps2[0]  # the stop law at the line
    # the same foe far up its lane, or stopped well before its line, cannot reach the junction in time
    assert not decide(foe(95.0, 5.0)).yielding[0]
    assert not decide(KnownVehicles.empty()).yielding[0]


def test_the_estimate_is_taken_on_the_unsafe_side():
    # a foe whose time to its stop line is just beyond the CAV's clearing time plus the gap becomes one to yield to
    # when its position is uncertain
    # (clearing 39.5 m from 5 m/s at 1.5 m/s²: 4.65 s, + 2 s; the foe's front 83.75 m away at 12 m/s: 6.98 s)
    assert not decide(foe(86.0, 12.0)).yielding[0]
    assert decide(foe(86.0, 12.0, pos_var=9.0)).yielding[0]


def test_equal_rank_first_come_first_served():
    assert decide(foe(30.0, 12.0), mutual=True).yielding[0]  # the foe reaches its line first
    assert not decide(foe(30.0, 2.0), d_m=3.0, speed=3.0, mutual=True).yielding[0]  # the CAV does


def test_a_committed_cav_goes_on():
    # 12 m/s, 10 m before the line: it cannot stop there at |z_min| = 3 m/s², so it does not try
    assert not decide(foe(30.0, 12.0), d_m=10.0, speed=12.0).yielding[0]


def test_approach_speed_bound_on_a_yielding_link_only():
    c = CFG.control
    dec = decide(KnownVehicles.empty(), d_m=10.0, speed=12.0)
    assert dec.approaching[0]
    # within ϑ·T_a of the line the bound asks for v_a at once: u ≤ (v_a − ϑ)/T_a
    assert dec.u_limit_mps2[0] == pytest.approx(c.junction_approach_speed_mps - 12.0)
    slow = decide(KnownVehicles.empty(), d_m=50.0, speed=5.0)
    assert slow.u_limit_mps2[0] > 0.0  # slow and far: the bound does not bind
    priority = decide(KnownVehicles.empty(), d_m=10.0, speed=12.0, prior=False)
    assert not priority.approaching[0] and np.isinf(priority.u_limit_mps2[0])


def test_brakes_for_a_vehicle_crossing_inside_the_junction_even_on_a_priority_link():
    inside = foe(-3.0, 6.0)  # its centre 3 m past its stop line, crossing
    dec = decide(inside, d_m=15.0, speed=10.0, prior=False)
    assert dec.yielding[0] and dec.u_limit_mps2[0] < 0.0
    waiting = foe(-3.0, 0.0)  # one stopped inside waits (for this CAV, perhaps): no deadlock
    assert not decide(waiting, d_m=15.0, speed=10.0, prior=False).yielding[0]


def test_switch_off():
    off = dataclasses.replace(CFG, control=dataclasses.replace(CFG.control, junction_lookahead_m=1.0))
    dec = junction_decisions(foe(30.0, 12.0), own(20.0, 5.0), np.array([0]), np.array([20.0]), table(), off)
    assert not dec.approaching[0] and not dec.yielding[0]
    none = junction_decisions(foe(30.0, 12.0), own(20.0, 5.0), np.array([-1]), np.array([20.0]), table(), CFG)
    assert not none.yielding[0]


def test_the_table_of_a_network_file():
    sumolib = pytest.importorskip("sumolib")
    net = sumolib.net.readNet(str(ROOT / "sumo_scenarios/urban_4lane/urban_4lane.net.xml"))
    jm = JunctionMap(net)
    assert jm.n_links > 0 and jm.yields.any()
    assert (jm.foe_valid.sum(axis=1) > 0).tolist() == jm.has_foes.tolist()
    assert not (jm.yields & ~jm.has_foes).any()
    norm = np.linalg.norm(jm.foe_dir[jm.foe_valid], axis=1)
    np.testing.assert_allclose(norm, 1.0)
    # every link of the table starts at an unsignalised junction, and links at traffic lights are not in it
    for (lane_id, edge_id), ell in jm._link.items():
        conn = [c for c in net.getLane(lane_id).getOutgoing() if c.getTo().getID() == edge_id][0]
        assert not conn.getTLSID()
        assert jm.link(lane_id, edge_id) == ell
    assert jm.link("no_such_lane", "x") == -1
