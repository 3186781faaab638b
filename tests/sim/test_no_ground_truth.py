"""No ground truth reaches a decision (MODEL 7, 10): decisions depend on what the sensors, reports and broadcasts
gave, and change with nothing else.

* Two worlds that differ only in a vehicle no sensor can measure (hidden behind a truck from the CAV's sensors and
  beyond every RSU's coverage) give identical decisions, slot after slot, for every heuristic baseline; ``genie``,
  which reads the truth, does not.
* Fed with (effectively) the truth, i.e. ideal on-board sensors seeing everything, the controller of the baselines
  equals ``genie``.
"""

from __future__ import annotations

import numpy as np
import pytest

from agents.baselines import BASELINES
from isac_cosim.config import CAV_NAVIGATION, load_config
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.traffic.fake import FakeBackend, FakeVehicle
from two_worlds import COVERAGE_M, FAR_LANE, RSU, RoutedFakeBackend, routed_world, world


def decisions(policy: str, hidden_speed_mps: float, slots: int = 25, routed: bool = False) -> list:
    cfg = load_config(None, ["radio.n_resource_units=16", "radio.cluster_size=1",
                             *(CAV_NAVIGATION if routed else ())])
    pol = BASELINES[policy](cfg)
    backend = (RoutedFakeBackend(routed_world(hidden_speed_mps), road_m=10_000, n_lanes=FAR_LANE + 1) if routed
               else FakeBackend(world(hidden_speed_mps), road_m=10_000, n_lanes=3))
    sim = CoSimulation(backend, RSU, cfg, pol)
    sim.selection.coverage_m = min(sim.selection.coverage_m, COVERAGE_M)
    sim.start()
    out = []
    for _ in range(slots):
        view = sim.prepare_long()
        controls = pol.long_term(view)
        sim.commit_long(controls)
        out.append(("controls", controls.u_mps2.copy(), controls.alpha_rad.copy(),
                    None if controls.subscribe is None else controls.subscribe.copy()))
        for t in range(sim.n_short):
            short = sim.prepare_short(t)
            req = pol.requests(short)
            plan = pol.radio_plan(short, req & (short.candidates.rows >= 0))
            out.append(("requests", req.copy(), plan.demand_ru.copy()))
            sim.commit_short(req, plan)
        sim.finish_long()
    hidden = int(np.flatnonzero(sim.snapshot.ids == "hidden")[0])
    if routed:
        return out, sim.snapshot.speed_mps[hidden], sim
    return out, sim.snapshot.speed_mps[hidden]


def assert_same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for da, db in zip(a, b):
        assert da[0] == db[0]
        for xa, xb in zip(da[1:], db[1:]):
            if xa is None:
                assert xb is None
            else:
                np.testing.assert_array_equal(xa, xb)


TRUTHLESS = sorted(name for name, cls in BASELINES.items() if not cls.reads_truth)
"""Every baseline not handed the truth: a new one is tested without being named here."""


def test_only_the_upper_bounds_are_handed_the_truth():
    assert sorted(set(BASELINES) - set(TRUTHLESS)) == ["genie", "genie_leader"]
    assert len(TRUTHLESS) >= 10


@pytest.mark.parametrize("policy", TRUTHLESS)
def test_a_vehicle_no_sensor_can_measure_changes_no_decision(policy):
    a, speed_a = decisions(policy, 8.0)
    b, speed_b = decisions(policy, 14.0)
    assert abs(speed_a - speed_b) > 3.0, "the two worlds do differ"
    assert_same(a, b)


ROUTED = ["none", "all", "voi"]
"""The lateral and junction decisions are the controller's, shared by every baseline: three paths of knowledge
(on-board only, every report, the VoI's choice) are enough."""


@pytest.mark.parametrize("policy", ROUTED)
def test_lane_changes_and_junction_yields_use_no_ground_truth(policy):
    """The routed scene (MODEL 7.4a/b): the CAV changes lanes on its own gap check and yields at the junction by its
    right of way, identically in two worlds that differ only in a foe approaching the junction that nothing
    measures."""
    a, speed_a, sim = decisions(policy, 8.0, slots=30, routed=True)
    b, speed_b, _ = decisions(policy, 14.0, slots=30, routed=True)
    assert abs(speed_a - speed_b) > 3.0, "the two worlds do differ"
    assert_same(a, b)
    cav = int(np.flatnonzero(sim.snapshot.ids == "cav")[0])
    assert sim.snapshot.lane_index[cav] >= 1, "the CAV changed lanes"
    assert any(d[0] == "controls" and d[2][0] != 0.0 for d in a), "it steered"
    assert any(d[0] == "controls" and d[1][0] < 0.0 for d in a), "it slowed for the junction"


def test_the_genie_sees_the_hidden_car_and_decides_differently():
    """The same pair of worlds separates ``genie``, which reads the truth of every vehicle within Δq_th: the hidden car
    is its CAV's second vehicle ahead, so its speed enters the genie's law. (This also shows the test above could
    fail.)"""
    a, _ = decisions("genie", 8.0, slots=10)
    b, _ = decisions("genie", 14.0, slots=10)
    controls = [(da[1], db[1]) for da, db in zip(a, b) if da[0] == "controls"]
    assert any(not np.array_equal(ua, ub) for ua, ub in controls)


def test_with_ideal_sensors_the_controller_equals_genie():
    """On-board sensors that see everything, exactly and at once (no noise, full circle, no occlusion threshold, no
    confirmation delay), on a scene of constant speeds: the CAV's knowledge is the truth, and ``none`` (the controller
    on its own knowledge) commands what ``genie`` (the controller on the truth) commands."""
    ideal = ["perception.fov_long_half_deg=180", "perception.range_long_m=300", "perception.visible_fraction=1e-9",
             "perception.sigma_pos_base_m=0", "perception.sigma_pos_per_m=0", "perception.sigma_speed_mps=0",
             "perception.confirm_slots=1", "radio.n_resource_units=8"]
    cfg = load_config(None, ideal)
    vehicles = [FakeVehicle("cav", True, x_m=0.0, lane=0, speed_mps=12.0),
                FakeVehicle("lead", False, x_m=25.0, lane=0, speed_mps=10.0, speed_profile=lambda t: 10.0),
                FakeVehicle("next", False, x_m=45.0, lane=0, speed_mps=10.0, speed_profile=lambda t: 10.0),
                FakeVehicle("side", False, x_m=15.0, lane=1, speed_mps=12.0, speed_profile=lambda t: 12.0)]
    sim = CoSimulation(FakeBackend(vehicles, road_m=10_000), RSU, cfg, BASELINES["none"](cfg))
    sim.start()
    none, genie = BASELINES["none"](cfg), BASELINES["genie"](cfg)
    for _ in range(5):
        view = sim.prepare_long()
        u_none = none.long_term(view).u_mps2
        u_genie = genie.long_term(view).u_mps2
        np.testing.assert_allclose(u_none, u_genie, atol=1e-6)
        sim.commit_long(none.long_term(view))
        for t in range(sim.n_short):
            short = sim.prepare_short(t)
            sim.commit_short(np.zeros(short.candidates.rows.shape, bool), none.radio_plan(short, np.zeros(
                short.candidates.rows.shape, bool)))
        sim.finish_long()
    assert np.isfinite(view.leader.gap_m).all()
