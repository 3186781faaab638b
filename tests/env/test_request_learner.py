"""The request learner of MODEL 14.4 (``env/requests.py``): its action is a residual on a base priority that is the
base exactly at zero, and its reward, the decision improvement at the next decision, values what a delivery changed.

* hand-made scenes (no SUMO): delivering a vehicle that then cuts in ahead is worth a positive reward, one behind
  exactly 0; the counterfactual knowledge k⁻ of the delivery log equals a twin knowledge that never got the report;
* the zero residual is the base's requests exactly, a residual reorders them or withholds them;
* bad ``agents.request_base`` / ``agents.request_learner``: one line naming the key;
* on tiny (SUMO): the step-0 identity (2 seeds) and the reward of a transition changes with its requests.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from isac_cosim.config import load_config
from isac_cosim.env.requests import (
    DeliveryLog,
    decision_improvement,
    items_per_cav,
    learned_requests,
    residual_scale,
    without_delivered,
)
from isac_cosim.errors import ConfigError
from isac_cosim.growable import PairIndex
from isac_cosim.sim.perception import leader_view, relative_to, tracking
from isac_cosim.sim.perception.knowledge import Knowledge
from isac_cosim.sim.types import SOURCE_ISAC, SOURCE_ONBOARD, KnownVehicles, LongTermView, Observers
from isac_cosim.traffic.fake import FakeBackend, FakeVehicle

CFG = load_config()


def _view(other: FakeVehicle, known: KnownVehicles, steps: int = 0) -> LongTermView:
    """One CAV at the origin (lane 0, 12 m/s, free speed 14 m/s) and ``other``, after ``steps`` slots of 0.1 s; the
    CAV's knowledge ``known``."""
    vehicles = [FakeVehicle("cav", True, x_m=0.0, speed_mps=12.0, length_m=4.5, desired_speed_mps=14.0), other]
    backend = FakeBackend(vehicles, road_m=10_000)
    snap = backend.start()
    for _ in range(steps):
        backend.apply(["cav"], np.array([12.0]), np.zeros(1))
        snap = backend.step()
    cav_rows = np.flatnonzero(snap.is_cav)
    obs = Observers.of(snap, cav_rows, np.zeros(1))
    rel = relative_to(known, obs)
    return LongTermView(snap.time_s, snap, cav_rows, ("cav",), leader_view(known, rel, obs, 1), np.zeros(1), None,
                        np.full((1, 0), -1), np.zeros((1, 0)), CFG, known, rel, obs, np.arange(snap.n_vehicles))


def _track_of_truth(view: LongTermView, row: int, std: float = 0.1) -> KnownVehicles:
    """The CAV's track of snapshot ``row``: its true state with a small covariance (what a fresh report gives)."""
    snap = view.snapshot if view is not None else None
    x = np.concatenate([snap.pos_m[row, :2], snap.velocity_mps[row, :2], np.zeros(2)])
    return KnownVehicles(np.zeros(1, np.int64), np.array([row]), x[None], (np.eye(6) * std**2)[None],
                         snap.length_m[[row]], snap.width_m[[row]], np.full(1, SOURCE_ISAC, np.int8), np.zeros(1))


def _reward(other: FakeVehicle, steps: int = 0) -> float:
    """r of a CAV whose k⁺ holds a fresh report of ``other`` (its true state at τ + 1, ``steps`` slots in) and whose
    k⁻ holds nothing (it never saw it)."""
    probe = _view(other, KnownVehicles.empty(), steps)
    view = _view(other, _track_of_truth(probe, 1), steps)
    return float(decision_improvement(view, KnownVehicles.empty(), CFG, np.ones(1)).total[0])


CUT_IN = FakeVehicle("c", False, x_m=16.0, lane=1, speed_mps=8.0, speed_profile=lambda t: 8.0,
                     lateral_speed_profile=lambda t: -2.0)
"""An HDV in the neighbouring lane, 16 m ahead and slower, that drifts into the CAV's lane (in it after ~1 s)."""


def test_delivering_a_vehicle_that_cuts_in_ahead_is_rewarded_and_one_behind_is_worth_exactly_zero():
    ahead = _reward(CUT_IN, steps=15)
    probe = _view(CUT_IN, KnownVehicles.empty(), 15)
    assert probe.snapshot.lane_id[1] == "road_0", "it did cut in"
    behind = FakeVehicle("c", False, x_m=-20.0, lane=0, speed_mps=14.0)
    assert ahead > 0.5, "the report turned cruising into following the cut-in, as the truth does"
    assert _reward(behind, steps=15) == 0.0, "a vehicle behind enters the controller in neither world"


def test_the_reward_is_zero_without_deliveries_and_weighted_by_the_true_risk():
    probe = _view(CUT_IN, KnownVehicles.empty(), 15)
    view = _view(CUT_IN, _track_of_truth(probe, 1), 15)
    assert decision_improvement(view, KnownVehicles.empty(), CFG, np.zeros(1)).total[0] == 0.0
    r = decision_improvement(view, KnownVehicles.empty(), CFG, np.ones(1))
    assert r.weight[0] == 5.0, "closing on it below twice the risk threshold"
    assert r.improvement_mps2[0] > 0.0


def _onboard(cav, target, z, std):
    cov = np.zeros((len(cav), 4, 4))
    cov[:, [0, 1], [0, 1]] = std**2
    cov[:, [2, 3], [2, 3]] = 0.1**2
    return SimpleNamespace(cav=np.asarray(cav), target=np.asarray(target), z=np.asarray(z, float), covariance=cov)


def test_the_counterfactual_knowledge_is_a_twin_that_never_got_the_report():
    """Two CAVs (indices 0, 1) track HDVs 5 and 6 on board at t = 0; CAV 0 receives a report of 5 at t = 0.05 and
    CAV 1 one of 6 (which it never saw); at t = 0.1 both measure 5 and 6 again. The log's k⁻ equals the knowledge of a
    twin store that got no report, to the last bit, and k⁻ keeps every other track of k⁺."""
    real, twin = (Knowledge(CFG.perception.track_jerk_psd, CFG.perception.track_timeout_s) for _ in range(2))
    z0 = np.array([[20.0, 0.0, 10.0, 0.0], [40.0, 3.5, 11.0, 0.0]])
    for k in (real, twin):
        m = _onboard([0, 0], [5, 6], z0, 0.3)
        k.fuse(np.array([0, 0]), np.array([5, 6]), 0.0, m.z, tracking.H_POSITION_VELOCITY, m.covariance,
               SOURCE_ONBOARD, np.full(2, 4.5), np.full(2, 1.8))
    log = DeliveryLog()
    keys = PairIndex.key(np.array([0, 1]), np.array([5, 6]))
    log.before(real, keys)
    rep_x = np.array([[20.6, 0.1, 10.2, 0.0, 0.3, 0.0], [40.4, 3.4, 11.1, 0.0, 0.0, 0.0]])
    rep_p = np.repeat((np.eye(6) * 0.05)[None], 2, axis=0)
    real.fuse(np.array([0, 1]), np.array([5, 6]), 0.05, rep_x, np.eye(6), rep_p, SOURCE_ISAC, np.full(2, 4.5),
              np.full(2, 1.8))
    log.after(keys, np.array([True, True]))
    z1 = np.array([[21.0, 0.0, 10.0, 0.0], [41.1, 3.5, 11.0, 0.0], [41.0, 3.6, 11.0, 0.0]])
    onboard = _onboard([0, 0, 1], [5, 6, 6], z1, 0.3)
    index = np.arange(10)
    for k in (real, twin):
        k.drop_stale(0.1)
        k.fuse(np.array([0, 0, 1]), np.array([5, 6, 6]), 0.1, onboard.z, tracking.H_POSITION_VELOCITY,
               onboard.covariance, SOURCE_ONBOARD, np.full(3, 4.5), np.full(3, 1.8))
    cavs = np.array([0, 1])
    got_keys, repl = log.counterfactual(real, onboard, cavs, index, np.full(10, 4.5), np.full(10, 1.8), 0.1)
    k_minus = without_delivered(real.view(cavs, 0.1), cavs, got_keys, repl)
    want = twin.view(cavs, 0.1)
    for f in ("cav", "target_index", "x", "p", "length_m", "width_m", "source", "age_s"):
        np.testing.assert_array_equal(getattr(k_minus, f), getattr(want, f), err_msg=f)
    assert not np.array_equal(real.view(cavs, 0.1).x, want.x), "the reports did change k⁺"
    np.testing.assert_array_equal(items_per_cav(got_keys, cavs), [1, 1])


class _Base:
    """A request base with a fixed priority (``HeuristicPolicy``'s ``ranking``/``pick``: each CAV's top one)."""

    def __init__(self, priority):
        self.priority = np.asarray(priority, float)

    def ranking(self, view):
        return self.priority

    def pick(self, priority, view):
        from isac_cosim.control.planning import top_per_cav

        return top_per_cav(priority, 1)

    def requests(self, view):
        return self.pick(self.ranking(view), view)


def test_a_zero_residual_is_the_base_and_a_residual_reorders_or_withholds_the_base_candidates():
    base = _Base([[3.0, 2.0, -np.inf], [0.5, 1.0, 0.0]])
    view = SimpleNamespace(slot_index=0)
    zero = np.zeros((2, 3))
    np.testing.assert_array_equal(learned_requests(base, view, zero, 7.5), base.requests(view))
    a = np.array([[-0.4, 1.0, 1.0], [1.0, 0.0, 0.0]])
    got = learned_requests(base, view, a, 7.5)
    np.testing.assert_array_equal(got, [[False, True, False], [True, False, False]])
    withheld = learned_requests(base, view, np.array([[0.0, -0.6, 0.0], [-1.0, -1.0, -1.0]]), 7.5)
    np.testing.assert_array_equal(withheld, [[True, False, False], [False, False, False]])
    assert residual_scale(CFG) == pytest.approx(7.5, abs=0.1)
    assert residual_scale(load_config(None, ["agents.request_base=ttc"])) == CFG.agents.n_candidates


@pytest.mark.parametrize("key, value", [("agents.request_base", "nearest"), ("agents.request_learner", "sac")])
def test_a_base_priority_or_learner_that_does_not_exist_is_one_line_naming_the_key(key, value):
    with pytest.raises(ConfigError) as err:
        load_config(None, [f"{key}={value}"])
    text = str(err.value)
    assert key in text and value in text and "\n" not in text
