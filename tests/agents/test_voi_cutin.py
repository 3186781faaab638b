"""The ``voi`` heuristic requests a cut-in at once (issue 12, MODEL 8 fallback rule): a scripted scene on the fake
backend where an HDV appears in the adjacent lane and drifts into the CAV's lane while other HDVs, scored long ago,
compete for the same radio budget."""

from __future__ import annotations

import numpy as np
import pytest

from agents.baselines import ValueOfInformation
from isac_cosim.config import load_config
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.traffic.fake import FakeBackend, FakeVehicle
from isac_cosim.traffic.rsus import RsuSite

APPEARS_S = 3.0
"""The cutter enters the road (and can first become a candidate) at this time, after the others' windows fill."""


class Watch:
    """Observer: the first time the cutter is one of the CAV's candidates, and the first time the CAV requests it."""

    def __init__(self) -> None:
        self.candidate_s: float | None = None
        self.requested_s: float | None = None
        self.snapshot = None

    def on_long_slot(self, record) -> None:
        self.snapshot = record.snapshot
        cav = int(np.flatnonzero(record.cav_rows == _row(record.snapshot, "cav"))[0])
        cutter = _row(record.snapshot, "cutter")
        if self.candidate_s is None and cutter >= 0 and (record.candidates.rows[cav] == cutter).any():
            self.candidate_s = record.time_s

    def on_short_slot(self, record) -> None:
        snap = self.snapshot
        cutter = _row(snap, "cutter")
        hit = (record.request_cav_rows == _row(snap, "cav")) & (record.request_target_rows == cutter)
        if self.requested_s is None and cutter >= 0 and hit.any():
            self.requested_s = record.time_s

    def on_close(self, *args) -> None:
        pass


def _row(snap, vid: str) -> int:
    rows = np.flatnonzero(snap.ids == vid)
    return int(rows[0]) if rows.size else -1


def scene(cutter_lateral_mps: float) -> list[FakeVehicle]:
    steady = lambda t: 12.0  # noqa: E731
    others = [FakeVehicle(f"h{i}", False, lane=lane, x_m=x, speed_mps=12.0, speed_profile=steady)
              for i, (lane, x) in enumerate([(1, 40.0), (0, 15.0), (0, 60.0), (2, 70.0), (1, 95.0), (2, -20.0)])]
    cutter = FakeVehicle("cutter", False, depart_s=APPEARS_S, lane=2, x_m=12.0 + 12.0 * APPEARS_S, speed_mps=12.0,
                         speed_profile=steady, lateral_speed_profile=lambda t: cutter_lateral_mps)
    return [FakeVehicle("cav", True, lane=1, x_m=0.0, speed_mps=12.0), *others, cutter]


@pytest.mark.parametrize("lateral_mps", [-1.0, 0.0], ids=["cutting-in", "steady"])
def test_a_new_candidate_is_requested_within_half_a_second(lateral_mps):
    """The cutter appears 12 m ahead of the CAV's front in the left lane, moving right at 1 m/s (it enters the CAV's
    lane within ~2 s); the six others have had their VoI windows filling since t = 0. Within 0.5 s of becoming a
    candidate it is requested: it has no VoI yet, and the fallback rule ranks it by estimated TTC ahead of the
    scored ones (the radio budget admits only two reports per slot)."""
    cfg = load_config(None, ["radio.n_resource_units=4", "perception.share_range_m=200", "voi.min_samples=8"])
    rsus = [RsuSite(f"rsu_{i}", np.array([x, 14.0, 15.0]), np.array([1.0, 0.0, 0.0]), "test")
            for i, x in enumerate((0.0, 120.0, 240.0))]
    watch = Watch()
    sim = CoSimulation(FakeBackend(scene(lateral_mps), n_lanes=3, road_m=10_000), rsus, cfg,
                       ValueOfInformation(cfg), observers=[watch])
    sim.start()
    sim.run(APPEARS_S + 1.5)
    assert sim.stats.voi_selected_count > 0, "the others were scored and selected before the cutter appeared"
    assert watch.candidate_s is not None and watch.candidate_s <= APPEARS_S + 0.2
    assert watch.requested_s is not None, "never requested"
    assert watch.requested_s - watch.candidate_s <= 0.5
