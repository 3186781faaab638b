"""The scene of the no-ground-truth tests (MODEL 10): two worlds that differ only in a car no sensor can measure.

A CAV behind a 16 m truck; the 'hidden' car drives ahead of the truck in the same lane, where the truck covers it
from the CAV's sensors, and beyond the RSU's coverage (limited to :data:`COVERAGE_M`), so the network cannot sense
it either. The truck and the other HDVs follow scripted speeds (they do not react to the hidden car); the hidden car
is 14 m ahead of the truck, slower (8 m/s) in one world and faster (14 m/s) in the other. Used by
``tests/sim/test_no_ground_truth.py`` (every baseline) and ``tests/integration/test_residual_policy.py`` (the
checkpoint's path).

The routed scene (:func:`routed_world`, :class:`RoutedFakeBackend`) adds the lateral and junction decisions of MODEL
7.4a/b: the CAV's lane ends, so it changes lanes on its own gap check, and its route crosses an unsignalised junction
whose right of way makes it yield to a foe it sees and to one no sensor can measure (200 m beside the road, beyond
the RSU's reach), the only difference between the two worlds.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from isac_cosim.traffic.fake import FakeBackend, FakeVehicle
from isac_cosim.traffic.junctions import FoeLane, JunctionMap
from isac_cosim.traffic.rsus import RsuSite

RSU = [RsuSite("rsu_0", np.array([-80.0, 10.0, 15.0]), np.array([1.0, 0.0, 0.0]), "test")]
COVERAGE_M = 128.5
"""The RSU's acquisition range in these scenes [m]: the hidden car stays beyond it."""
SPEEDS_MPS = (8.0, 14.0)
"""The hidden car's speed in the two worlds."""


def world(hidden_speed_mps: float) -> list[FakeVehicle]:
    """The vehicles of one world (module docstring)."""
    return [FakeVehicle("cav", True, x_m=0.0, lane=0, speed_mps=10.0),
            FakeVehicle("truck", False, x_m=20.0, lane=0, speed_mps=10.0, length_m=16.0, width_m=2.6,
                        speed_profile=lambda t: 10.0 - 0.5 * np.sin(t)),
            FakeVehicle("hidden", False, x_m=50.0, lane=0, speed_mps=hidden_speed_mps,
                        speed_profile=lambda t, v=hidden_speed_mps: v + 2.0 * np.sin(3.0 * t)),
            FakeVehicle("side", False, x_m=25.0, lane=1, speed_mps=10.0, speed_profile=lambda t: 10.0 + np.sin(t)),
            FakeVehicle("cav_b", True, x_m=-130.0, lane=1, speed_mps=11.0)]


def limit_coverage(monkeypatch) -> None:
    """Every ``Selection`` built while the test runs acquires HDVs within :data:`COVERAGE_M` only."""
    from isac_cosim.sim.selection import Selection

    init = Selection.__init__

    def limited(self, *args, **kwargs):
        init(self, *args, **kwargs)
        self.coverage_m = min(self.coverage_m, COVERAGE_M)

    monkeypatch.setattr(Selection, "__init__", limited)


# ------------------------------------------------------------------------------- lane changes and a junction
JUNCTION_X_M = 70.0
"""Where the road of the routed scene meets an unsignalised junction (MODEL 7.4a, 7.4b) [m]."""
FAR_LANE = 50
"""The fake lane of the hidden foe: 200 m beside the road, beyond every sensor's and the RSU's reach."""
JUNCTIONS = JunctionMap.from_links([(("road_1", "next"), 20.0, [
    FoeLane((JUNCTION_X_M, 2 * 4.0), (1.0, 0.0), 300.0, 4.0, True, False),
    FoeLane((JUNCTION_X_M, FAR_LANE * 4.0), (1.0, 0.0), 300.0, 4.0, True, False)])])
"""The junction's one link (from lanes 1 and 2), which yields to two foe lanes: along lane 2 (seen) and along the
far lane (the hidden foe's)."""


class RoutedFakeBackend(FakeBackend):
    """The fake road with the CAVs' route and a junction: lane 0 does not continue their route past
    :data:`JUNCTION_X_M` (so a CAV there must change left, MODEL 7.4a), and from lanes 1 and 2 the route crosses the
    junction on a link that yields to :data:`JUNCTIONS`' foe lanes (MODEL 7.4b). Past the junction nothing binds.
    A CAV whose centre crosses a lane border is in the new lane (as SUMO's sublane model does)."""

    def _snapshot(self, events, accel):
        for st in self._active.values():
            if st["cav"]:
                half = 0.5 * self.lane_width_m
                while st["lat"] > half and st["lane"] < self.n_lanes - 1:
                    st["lane"] += 1
                    st["lat"] -= self.lane_width_m
                while st["lat"] < -half and st["lane"] > 0:
                    st["lane"] -= 1
                    st["lat"] += self.lane_width_m
        snap = super()._snapshot(events, accel)
        left = JUNCTION_X_M - (snap.pos_m[:, 0] + 0.5 * snap.length_m)
        cav = snap.is_cav & (left > 0.0)
        routes = np.full((snap.n_vehicles, 3), np.nan)
        routes[snap.is_cav] = np.inf
        routes[cav, 0] = left[cav]
        link = np.where(cav & (snap.lane_index >= 1), 0, -1).astype(np.int64)
        return dataclasses.replace(snap, route_lanes_m=routes, lane_end_m=np.where(cav, left, np.inf),
                                   junction_link=link, junctions=JUNCTIONS)


def routed_world(hidden_speed_mps: float) -> list[FakeVehicle]:
    """The routed scene: a CAV in lane 0 that must change left, an HDV beside it, an HDV approaching the junction
    along lane 2 (a foe it sees), and the hidden foe on the far lane approaching the junction at
    ``hidden_speed_mps``, which no sensor and no RSU can measure."""
    return [FakeVehicle("cav", True, x_m=0.0, lane=0, speed_mps=10.0),
            FakeVehicle("side", False, x_m=30.0, lane=1, speed_mps=10.0, speed_profile=lambda t: 10.0 + np.sin(t)),
            FakeVehicle("crossing", False, x_m=40.0, lane=2, speed_mps=9.0, speed_profile=lambda t: 9.0),
            FakeVehicle("hidden", False, x_m=60.0, lane=FAR_LANE, speed_mps=hidden_speed_mps,
                        speed_profile=lambda t, v=hidden_speed_mps: v + 2.0 * np.sin(3.0 * t))]
