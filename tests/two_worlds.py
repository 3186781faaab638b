"""The scene of the no-ground-truth tests (MODEL 10): two worlds that differ only in a car no sensor can measure.

A CAV behind a 16 m truck; the 'hidden' car drives ahead of the truck in the same lane, where the truck covers it
from the CAV's sensors, and beyond the RSU's coverage (limited to :data:`COVERAGE_M`), so the network cannot sense
it either. The truck and the other HDVs follow scripted speeds (they do not react to the hidden car); the hidden car
is 14 m ahead of the truck, slower (8 m/s) in one world and faster (14 m/s) in the other. Used by
``tests/sim/test_no_ground_truth.py`` (every baseline) and ``tests/integration/test_residual_policy.py`` (the
checkpoint's path).
"""

from __future__ import annotations

import numpy as np

from isac_cosim.traffic.fake import FakeVehicle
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
