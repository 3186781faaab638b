"""Roles belong to road vehicles: other traffic is never a CAV, in the marker, the fake backend and the snapshot."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from isac_cosim.config import Config
from isac_cosim.traffic.fake import FakeBackend, FakeVehicle
from isac_cosim.traffic.roles import ROAD_VEHICLE_CLASSES, is_road_vehicle, make_role_marker
from isac_cosim.traffic.snapshot import empty_snapshot


def traffic(**kw):
    return dataclasses.replace(Config().traffic, **kw)


OTHER = ("rail", "tram", "rail_urban", "bicycle", "pedestrian", "ship", "ignoring", "scooter")


def test_classes():
    assert {"passenger", "taxi", "bus", "coach", "truck", "trailer", "delivery", "emergency", "motorcycle", "moped",
            "evehicle", "custom1", "custom2"} <= ROAD_VEHICLE_CLASSES
    assert not any(is_road_vehicle(c) for c in OTHER)


@pytest.mark.parametrize("kw, params", [
    ({"cav_share": 1.0}, {}),
    ({"role_mode": "pattern", "cav_vtype_pattern": "."}, {}),
    ({}, {"t": {"isac.role": "CAV"}}),
])
def test_other_traffic_is_never_a_cav_in_any_mode(kw, params):
    marker, _ = make_role_marker(traffic(**kw), 0, params)
    assert all(marker.is_cav(f"v{i}", "t", "passenger") for i in range(20))
    for vclass in OTHER:
        assert not any(marker.is_cav(f"v{i}", "t", vclass) for i in range(20))
        assert marker.cav_probability("t", vclass) == 0.0
    assert marker.cav_probability("t", "bus") == 1.0


def test_cav_probability_is_the_share_for_random_roles():
    marker, _ = make_role_marker(traffic(cav_share=0.3), 0, {})
    assert marker.cav_probability("anything") == 0.3
    draws = np.mean([marker.is_cav(f"veh{i}", "x", "truck") for i in range(4000)])
    assert abs(draws - 0.3) < 4 * np.sqrt(0.3 * 0.7 / 4000)


def test_fake_backend_reports_classes_and_refuses_a_rail_cav():
    backend = FakeBackend([FakeVehicle("car", True), FakeVehicle("bike", False, vclass="bicycle")])
    snap = backend.start()
    assert snap.vclass.tolist() == ["passenger", "bicycle"] and snap.vclass.dtype == object
    with pytest.raises(ValueError, match="a CAV must be a road vehicle"):
        FakeVehicle("train", True, vclass="rail")


def test_snapshots_without_classes_are_passenger_cars():
    snap = empty_snapshot(3.0)
    assert snap.vclass.shape == (0,) and snap.vclass.dtype == object
    snap = FakeBackend([FakeVehicle("a", False)]).start()
    assert dataclasses.replace(snap, vclass=None).vclass.tolist() == ["passenger"]
