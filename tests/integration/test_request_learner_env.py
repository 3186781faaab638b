"""The request learner in the environment on tiny (MODEL 14.4; needs SUMO):

* step-0 identity: with ``agents.request_learner: ddpg`` and zero request residuals the episode is its base
  (``voi_decision``, the default request base, driving) exactly: the run summary (``metrics.json``) is equal, 2 seeds;
* the reward of a transition changes when its requests change (from the same state, another residual in one
  long-term slot), and is 0 for every CAV that was delivered nothing;
* the two-worlds no-ground-truth test (``tests/two_worlds.py``) with learned requests: observations, requests and
  commands are the same in two worlds that differ only in a car no sensor can measure.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import two_worlds
from isac_cosim.config import load_config
from isac_cosim.env.core import EnvCore
from scenario_paths import TINY

pytestmark = pytest.mark.sumo


def _base(cfg):
    from agents.policy import make_base_policy, make_request_base

    return make_base_policy(cfg), make_request_base(cfg)


def _episode(sets, seed, action=None, duration_s=4.0):
    """Run tiny with zero CAV/RSU residuals; ``action(k, n_slots, n_cand)`` the request residuals of long-term slot k
    (None: no request action passed). Returns the run summary and the request rewards and items per slot."""
    cfg = load_config(None, ["time.warmup_s=6", f"time.duration_s={duration_s}", *sets])
    base, req = _base(cfg)
    env = EnvCore(TINY, cfg, base_policy=base, request_base=req)
    try:
        env.reset(seed)
        lay = env.layout
        out, k = [], 0
        while not env.finished:
            ra = None if action is None else action(k, lay.n_cav, lay.n_candidates)
            res = env.step(np.zeros((lay.n_cav, 2)), np.zeros((lay.n_rsu, lay.rsu_act_dim)), ra)
            if res.closes_long:
                k += 1
                if res.request_reward is not None:
                    out.append((res.request_reward.copy(), res.request_items.copy()))
        return env.sim.summary(), out
    finally:
        env.close()


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b))


@pytest.mark.parametrize("seed", [0, 1])
def test_an_untrained_request_learner_is_its_base_exactly(seed):
    want, _ = _episode(["agents.base_policy=voi_decision"], seed)
    got, rewards = _episode(["agents.base_policy=voi_decision", "agents.request_learner=ddpg"], seed,
                            lambda k, n, c: np.zeros((n, c)))
    diff = {k: (want[k], got.get(k)) for k in set(want) | set(got)
            if k != "wall_seconds" and not _same(want.get(k), got.get(k))}
    assert not diff, diff
    assert want["hdv_estimates_delivered"] > 0, "the base requests"
    items = np.concatenate([i for _, i in rewards])
    r = np.concatenate([x for x, _ in rewards])
    assert items.sum() > 0
    assert np.all(r[items == 0] == 0.0), "no delivery, no reward"


def test_the_reward_of_a_transition_changes_when_its_requests_change():
    sets = ["agents.base_policy=ttc", "agents.request_base=ttc", "agents.request_learner=ddpg"]
    _, zero = _episode(sets, 0, lambda k, n, c: np.zeros((n, c)))
    slot = next(k for k, (r, i) in enumerate(zero) if i.sum() > 0 and np.any(r != 0.0))

    def other(k, n, c):  # withhold every request of that one slot
        return np.full((n, c), -1.0) if k == slot else np.zeros((n, c))

    _, changed = _episode(sets, 0, other)
    for k in range(slot):
        np.testing.assert_array_equal(zero[k][0], changed[k][0])
    assert changed[slot][1].sum() == 0 and np.all(changed[slot][0] == 0.0)
    assert not np.array_equal(zero[slot][0], changed[slot][0]), (zero[slot], changed[slot])


@pytest.mark.parametrize("request_base", ["ttc", "voi_decision"])
def test_no_ground_truth_reaches_the_learned_requests(monkeypatch, request_base):
    """Two worlds that differ only in a car hidden behind a truck and beyond the RSU's coverage: an environment with
    learned requests (a fixed random actor on the CAV observations) sees the same observations and makes the same
    requests and commands, slot after slot; only its (truth-based) training reward may differ."""
    from test_residual_policy import _FakeEnv

    two_worlds.limit_coverage(monkeypatch)
    cfg = load_config(None, ["radio.n_resource_units=16", "radio.cluster_size=1", f"agents.base_policy={request_base}",
                             "time.warmup_s=0", "agents.request_learner=ddpg", f"agents.request_base={request_base}"])
    runs = []
    for hidden in two_worlds.SPEEDS_MPS:
        env = _FakeEnv(hidden, cfg, _base(cfg)[0])
        assert env.requests is not None
        w = np.random.default_rng(3).normal(size=(env.layout.cav_obs_dim, env.layout.n_candidates))
        env.reset(0)
        trace, n_req = [], 0
        while not env.finished:
            obs = env.cav_obs.copy()
            lay = env.layout
            ra = np.tanh(obs @ w)
            env.step(np.zeros((lay.n_cav, 2)), np.zeros((lay.n_rsu, lay.rsu_act_dim)), ra)
            rec = env.sim.last_short
            trace += [obs, rec.request_cav_rows.copy(), rec.request_target_rows.copy(),
                      np.asarray(env.sim._commanded.speed_mps).copy()]
            n_req += rec.request_cav_rows.size
        hid = int(np.flatnonzero(env.sim.snapshot.ids == "hidden")[0])
        runs.append((trace, env.sim.snapshot.speed_mps[hid], n_req))
        env.close()
    (a, va, n_a), (b, vb, _) = runs
    assert abs(va - vb) > 3.0, "the two worlds do differ"
    assert n_a > 0, "requests were made"
    assert len(a) == len(b)
    for xa, xb in zip(a, b):
        np.testing.assert_array_equal(xa, xb)


def test_the_controller_on_the_pairs_that_may_enter_is_the_controller():
    """``controls_on`` (the reward's three controller calls) evaluates a subset of the CAVs on the pairs that can enter
    the law: the same u and emergency flag as the controller on the whole view, on tiny's views and on the truth."""
    from isac_cosim.control.controller import heuristic_controls
    from isac_cosim.env.requests import controls_on, truth_knowledge
    from isac_cosim.sim.perception import relative_to

    cfg = load_config(None, ["time.warmup_s=6", "time.duration_s=3"])
    env = EnvCore(TINY, cfg)
    try:
        env.reset(0)
        lay = env.layout
        checked = 0
        while not env.finished:
            if env.t == 0 and env.view is not None:
                view = env.view
                truth = truth_knowledge(view, cfg.perception.share_range_m)
                some = np.flatnonzero(np.arange(view.cav_rows.size) % 2 == 0)
                for known, rel in ((view.known, view.relative), (truth, None)):
                    full = replace(view, known=known, relative=relative_to(known, view.observers))
                    u, _, e = heuristic_controls(full, cfg)
                    for cavs in (None, some):
                        u2, e2 = controls_on(view, known, rel, cfg, cavs)
                        sel = slice(None) if cavs is None else cavs
                        np.testing.assert_array_equal(u[sel], u2)
                        np.testing.assert_array_equal(e[sel], e2)
                checked += 1
            env.step(np.zeros((lay.n_cav, 2)), np.zeros((lay.n_rsu, lay.rsu_act_dim)))
        assert checked > 10
    finally:
        env.close()


@pytest.mark.parametrize("seed", [0, 1])
def test_an_untrained_request_checkpoint_is_its_base_exactly(tmp_path, seed):
    """The checkpoint path (``isac-cosim run --policy ckpt:...``): a zero request head (with zero CAV and RSU heads)
    on ``voi_decision`` gives that baseline's ``metrics.json`` exactly."""
    from test_residual_policy import IGNORED, _run

    from agents.checkpoint import load_checkpoint, random_checkpoint

    cfg = load_config(None, ["time.duration_s=3", "agents.base_policy=voi_decision", "agents.request_learner=ddpg"])
    layout = EnvCore(TINY, cfg, base_policy=_base(cfg)[0]).layout
    ckpt = random_checkpoint(tmp_path / "zero.pt", layout, agents=cfg.agents, zero=True)
    assert load_checkpoint(ckpt).req_actor is not None
    want = _run(tmp_path, f"base{seed}", "voi_decision", seed)
    got = _run(tmp_path, f"ckpt{seed}", f"ckpt:{ckpt}", seed)
    diff = {k: (want.get(k), got.get(k)) for k in set(want) | set(got)
            if k not in IGNORED and not _same(want.get(k), got.get(k))}
    assert not diff, diff
    assert want["hdv_estimates_delivered"] > 0


def test_no_ground_truth_reaches_a_request_checkpoint_as_a_plain_policy(tmp_path, monkeypatch):
    """The two worlds with a random checkpoint whose request head acts (``ttc`` base): the same observations,
    requests and commands slot after slot when ``CoSimulation`` drives it as a plain policy."""
    from test_residual_policy import _FakeEnv

    from agents.checkpoint import CheckpointPolicy, load_checkpoint, random_checkpoint
    from isac_cosim.sim.loop import CoSimulation
    from isac_cosim.traffic.fake import FakeBackend

    two_worlds.limit_coverage(monkeypatch)
    cfg = load_config(None, ["radio.n_resource_units=16", "radio.cluster_size=1", "agents.base_policy=ttc",
                             "time.warmup_s=0", "agents.request_learner=ddpg", "agents.request_base=ttc"])
    layout = replace(_FakeEnv(0.0, cfg, _base(cfg)[0]).layout, n_rsu=1)
    ckpt = load_checkpoint(random_checkpoint(tmp_path / "r.pt", layout, seed=3, agents=cfg.agents))

    class Trace:
        def __init__(self, policy) -> None:
            self.policy, self.items = policy, []

        def on_long_slot(self, record) -> None:
            self.items += [self.policy.agents.cav_obs.copy(), np.asarray(record.controls.u_mps2).copy()]

        def on_short_slot(self, record) -> None:
            self.items += [record.request_cav_rows.copy(), record.request_target_rows.copy()]

    runs = []
    for hidden in two_worlds.SPEEDS_MPS:
        policy = CheckpointPolicy(ckpt, _base(cfg)[0], ckpt.apply_action_mode(cfg), 4)
        assert policy.requests_of is not None
        trace = Trace(policy)
        sim = CoSimulation(FakeBackend(two_worlds.world(hidden), road_m=10_000, n_lanes=3), list(two_worlds.RSU), cfg,
                           policy, [trace])
        sim.run(2.5)
        hid = int(np.flatnonzero(sim.snapshot.ids == "hidden")[0])
        runs.append((trace.items, sim.snapshot.speed_mps[hid]))
    (a, va), (b, vb) = runs
    assert abs(va - vb) > 3.0, "the two worlds do differ"
    assert any(x.size for x in a if x.dtype.kind == "i"), "requests were made"
    assert len(a) == len(b)
    for xa, xb in zip(a, b):
        np.testing.assert_array_equal(xa, xb)
