"""The learned policy of MODEL 14 starts at its base and can only be shielded away from it (needs SUMO, except the
two-worlds test):

* step-0 identity: an untrained checkpoint (zero last layers) gives its base baseline's ``metrics.json`` exactly
  (tiny, 2 seeds on ``none``, 1 on ``ttc``, whose requests and radio plan the environment then uses);
* the reward of a long-term transition depends on its action (MODEL 14.1: computed after SUMO executed it);
* an adversarial actor that always pushes (+1) is held by the shield: no collision, the clip rate reported;
* no ground truth on the checkpoint's path: two worlds that differ only in a vehicle no sensor can measure give the
  same observations and the same executed commands.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

import two_worlds
from agents.checkpoint import load_checkpoint, random_checkpoint
from isac_cosim.config import load_config
from isac_cosim.env.core import EnvCore
from isac_cosim.runner import execute, prepare
from scenario_paths import TINY

torch.set_num_threads(1)

SAFETY_AND_RADIO = ("cr_ratio", "ttc_mean_s", "ttc_p05_s", "tet_s_per_veh_h", "collisions", "rear_cr_ratio",
                    "cutin_conflicts", "crb_theta_mean_rad2", "crb_d_mean_m2", "delivery_ratio",
                    "hdv_estimates_delivered", "items_requested", "sum_rate_mbps", "sumo_override_ratio")
IGNORED = {"wall_seconds", "policy", "policy_base", "clipped_actions", "cav_action", "residual_up_mps2",
           "residual_down_mps2", "shield", "residual_decisions", "residual_mean_abs_mps2", "shield_clip_rate",
           "emergency_rate"}


def _run(tmp_path, name: str, policy: str, seed: int, *sets: str) -> dict:
    cfg = load_config(None, ["time.warmup_s=6", "recording.enabled=false", f"seed={seed}", *sets])
    run = prepare(TINY, cfg, policy=policy, duration_s=6.0)
    execute(run, tmp_path / name, argv=["test"])
    return json.loads((tmp_path / name / "metrics.json").read_text())


def _checkpoint(tmp_path, base: str, **kwargs) -> str:
    cfg = load_config(None, ["time.duration_s=3", f"agents.base_policy={base}"])
    layout = EnvCore(TINY, cfg, base_policy=_base(cfg)).layout
    return str(random_checkpoint(tmp_path / f"{base}.pt", layout, agents=cfg.agents, **kwargs))


def _base(cfg):
    from agents.policy import make_base_policy

    return make_base_policy(cfg)


pytestmark = pytest.mark.sumo


@pytest.mark.parametrize("base, seed", [("none", 0), ("none", 1), ("ttc", 0)])
def test_an_untrained_checkpoint_is_its_base_exactly(tmp_path, base, seed):
    ckpt = _checkpoint(tmp_path, base, zero=True)
    want = _run(tmp_path, f"base{seed}", base, seed)
    got = _run(tmp_path, f"ckpt{seed}", f"ckpt:{ckpt}", seed)
    assert got["policy_base"] == base and got["residual_decisions"] > 0
    assert got["residual_mean_abs_mps2"] == 0.0
    for key in SAFETY_AND_RADIO:
        assert key in want, key
    diff = {k: (want.get(k), got.get(k)) for k in set(want) | set(got)
            if k not in IGNORED and want.get(k) != got.get(k)}
    assert not diff, diff
    if base == "ttc":
        assert want["items_requested"] > 0, "the base's requests are used"


def _long_rewards(action_value: float, slots_before: int = 40, seed: int = 3) -> tuple[dict, dict]:
    """Drive tiny with zero residuals for ``slots_before`` long-term slots, then one long-term slot with every CAV's
    residual at ``action_value``; the rewards of that transition and each CAV's speed at τ + 1."""
    cfg = load_config(None, ["time.warmup_s=6", "time.duration_s=20"])
    env = EnvCore(TINY, cfg)
    try:
        env.reset(seed)
        lay = env.layout
        zero_rsu = np.zeros((lay.n_rsu, lay.rsu_act_dim))
        for _ in range(slots_before * env.n_short):
            env.step(np.zeros((lay.n_cav, 2)), zero_rsu)
        act = np.zeros((lay.n_cav, 2))
        act[:, 0] = action_value
        for _ in range(env.n_short):
            res = env.step(act, zero_rsu)
        assert res.closes_long
        alive = np.flatnonzero(env.cav_alive)
        rewards = {env.slot_vehicle[s]: float(res.cav_reward[s]) for s in alive}
        snap = env.sim.snapshot
        speeds = {v: float(snap.speed_mps[snap.ids == v][0]) for v in rewards if (snap.ids == v).any()}
    finally:
        env.close()
    return rewards, speeds


def test_two_actions_from_the_same_state_give_different_rewards_in_the_same_transition():
    """MODEL 14.1: the reward is computed on the truth after SUMO executed the action, so braking (a₀ = −1) and
    pushing (a₀ = +1, as far as the shield allows) from the same state give different speeds at τ + 1 and different
    rewards for the same transition. (Computed on the snapshot at τ, as before, they would be equal.)"""
    r_brake, v_brake = _long_rewards(-1.0)
    r_push, v_push = _long_rewards(+1.0)
    common = sorted(set(r_brake) & set(r_push))
    assert common, "CAVs in the network"
    assert all(v_brake[v] < v_push[v] for v in common if v in v_brake and v in v_push), "the action acted"
    assert any(r_brake[v] != r_push[v] for v in common), (r_brake, r_push)


def test_an_adversarial_actor_that_always_pushes_is_held_by_the_shield(tmp_path):
    """Every CAV actor head saturated at +1 (accelerate): with the shield, no collision on tiny (2 seeds), and the
    shield's clip rate is reported (it cut the residual)."""
    path = _checkpoint(tmp_path, "none")
    data = torch.load(path, weights_only=False)
    head = data["cav_actor"]["heads"][0]
    last = max((k for k in head if k.endswith(".weight")), key=lambda k: int(k.split(".")[0]))
    head[last].zero_()
    head[last.replace("weight", "bias")].fill_(10.0)  # tanh(10) ≈ 1: push, whatever the state
    torch.save(data, path)
    assert np.allclose(load_checkpoint(path).act(np.zeros((2, data["layout"]["cav_obs_dim"])),
                                                 np.zeros((0, 1)))[0], 1.0, atol=1e-6)
    for seed in (0, 1):
        m = _run(tmp_path, f"push{seed}", f"ckpt:{path}", seed, "time.duration_s=20")
        assert m["collisions"] == 0, m
        assert m["shield_clip_rate"] > 0.0 and m["residual_mean_abs_mps2"] > 0.0, m
        assert m["sumo_override_ratio"] < 0.01


# ---------------------------------------------------------------------------------------------- one driver
class _Commands:
    """Records every long-term slot's executed controls."""

    def __init__(self) -> None:
        self.u: list[np.ndarray] = []
        self.alpha: list[np.ndarray] = []

    def on_long_slot(self, record) -> None:
        self.u.append(np.asarray(record.controls.u_mps2, float).copy())
        self.alpha.append(np.asarray(record.controls.alpha_rad, float).copy())

    def on_short_slot(self, record) -> None:
        pass


def _same(a: dict, b: dict) -> dict:
    """The entries of two metric dicts that differ (NaN equals NaN)."""
    def eq(x, y) -> bool:
        return x == y or (isinstance(x, float) and isinstance(y, float) and np.isnan(x) and np.isnan(y))
    return {k: (a.get(k), b.get(k)) for k in set(a) | set(b) if not eq(a.get(k), b.get(k))}


@pytest.mark.parametrize("base, sets", [("none", ()), ("ttc", ("agents.steer_residual=true",)),
                                        ("all", ("agents.cav_action=direct",))])
def test_a_checkpoint_as_a_plain_policy_drives_exactly_like_the_environment_core_driven_by_its_actors(
        tmp_path, base, sets):
    """Item 2 of issue 23: a checkpoint is a plain Policy of ``CoSimulation`` (``env/policy.py``). Against the
    environment core stepped with the checkpoint's actions on its observations (how ``isac-cosim run`` drove it
    before), a randomly initialised checkpoint gives the same commands in every long-term slot, the same run summary
    and the same residual activity."""
    from agents.policy import make_policy
    from isac_cosim.sim.loop import CoSimulation
    from isac_cosim.traffic.setup import make_backend

    cfg = load_config(None, ["time.warmup_s=8", "recording.enabled=false", f"agents.base_policy={base}", *sets])
    layout = EnvCore(TINY, cfg, base_policy=_base(cfg), duration_s=4.0).layout
    path = random_checkpoint(tmp_path / "r.pt", layout, seed=5, agents=cfg.agents)
    ckpt = load_checkpoint(path)
    run = prepare(TINY, load_config(None, ["time.warmup_s=8", "recording.enabled=false"]), policy=f"ckpt:{path}",
                  duration_s=4.0)
    meaning = ckpt.apply_action_mode(run.config)
    env_cmds = _Commands()
    core = EnvCore(TINY, meaning, route_files=[str(p) for p in run.scenario.route_files], duration_s=4.0,
                   observers=[env_cmds], base_policy=_base(meaning))
    core.reset(run.config.seed)
    while not core.finished:
        core.step(*ckpt.act(core.cav_obs, core.rsu_obs))
    want, want_activity = core.sim.summary(), core.activity.summary()
    core.close()
    policy = make_policy(run.policy_name, run.config, run=run)
    cmds = _Commands()
    backend = make_backend(run)
    try:
        sim = CoSimulation(backend, run.rsus, run.config, policy, [cmds], run.scenario.road_map)
        got = sim.run(run.duration_s)
    finally:
        backend.close()
    assert len(cmds.u) == len(env_cmds.u) > 0
    for a, b in zip(env_cmds.u + env_cmds.alpha, cmds.u + cmds.alpha):
        np.testing.assert_array_equal(a, b)
    assert not _same(want, got), _same(want, got)
    metrics = policy.run_metrics()
    assert {k: metrics[k] for k in want_activity} == want_activity
    assert (want_activity["residual_decisions"] > 0) == (meaning.agents.cav_action == "residual")
    assert metrics["policy_base"] == base and metrics["clipped_actions"] == core.clipped_total == 0


# ---------------------------------------------------------------------------------------------- two worlds
class _FakeEnv(EnvCore):
    """The environment core over ``traffic/fake.py`` (straight lanes, no road map), one RSU."""

    def __init__(self, hidden_speed_mps: float, config, base, world=None, duration_s: float = 2.5) -> None:
        super().__init__(TINY, config, base_policy=base, n_cav_slots=4, duration_s=duration_s)
        self.hidden_speed_mps = hidden_speed_mps
        self.world = world
        self.run = replace(self.run, rsus=list(two_worlds.RSU))
        self.layout = replace(self.layout, n_rsu=1)
        self.rsu_obs = np.zeros((1, self.layout.rsu_obs_dim), np.float32)

    def _make_backend(self, run):
        from isac_cosim.traffic.fake import FakeBackend

        vehicles = self.world() if self.world is not None else two_worlds.world(self.hidden_speed_mps)
        return FakeBackend(vehicles, road_m=10_000, n_lanes=3)

    def _road_map(self):
        return None


@pytest.mark.parametrize("base", ["none", "ttc"])
def test_no_ground_truth_reaches_the_checkpoint_observations_or_its_executed_commands(tmp_path, monkeypatch, base):
    """Two worlds that differ only in a car hidden behind a truck and beyond the RSU's coverage (128.5 m, as in
    ``tests/sim/test_no_ground_truth.py``): a randomly initialised checkpoint on its base sees the same observations
    and executes the same commands (shield and residual included), slot after slot; the hidden car's speed does
    differ."""
    two_worlds.limit_coverage(monkeypatch)
    cfg = load_config(None, ["radio.n_resource_units=16", "radio.cluster_size=1", f"agents.base_policy={base}",
                             "time.warmup_s=0"])
    runs = []
    for hidden in (8.0, 14.0):
        env = _FakeEnv(hidden, cfg, _base(cfg))
        ckpt = load_checkpoint(random_checkpoint(tmp_path / f"r{hidden}.pt", env.layout, seed=3))
        env.reset(0)
        trace = []
        while not env.finished:
            obs = env.cav_obs.copy()
            cav, rsu = ckpt.act(env.cav_obs, env.rsu_obs)
            phase = env.t == 0
            env.step(cav, rsu)
            trace.append(obs)
            if phase:
                trace.append(env.cav_executed.copy())
                trace.append(np.asarray(env.sim._commanded.speed_mps).copy())
        hid = int(np.flatnonzero(env.sim.snapshot.ids == "hidden")[0])
        runs.append((trace, env.sim.snapshot.speed_mps[hid], env.activity.summary()))
        env.close()
    (a, va, act_a), (b, vb, _) = runs
    assert abs(va - vb) > 3.0, "the two worlds do differ"
    assert act_a["residual_mean_abs_mps2"] > 0.0, "the random actor did act"
    assert len(a) == len(b)
    for xa, xb in zip(a, b):
        np.testing.assert_array_equal(xa, xb)


@pytest.mark.parametrize("base", ["none", "ttc"])
def test_no_ground_truth_reaches_the_checkpoint_as_a_plain_policy(tmp_path, monkeypatch, base):
    """The two worlds above, with the checkpoint as a plain policy of ``CoSimulation`` (how ``isac-cosim run`` drives
    it): the same CAV and RSU observations and the same executed commands, slot after slot."""
    from agents.checkpoint import CheckpointPolicy
    from isac_cosim.sim.loop import CoSimulation
    from isac_cosim.traffic.fake import FakeBackend

    two_worlds.limit_coverage(monkeypatch)
    cfg = load_config(None, ["radio.n_resource_units=16", "radio.cluster_size=1", f"agents.base_policy={base}",
                             "time.warmup_s=0"])
    rsus = list(two_worlds.RSU)
    layout = replace(_FakeEnv(0.0, cfg, _base(cfg)).layout, n_rsu=1)
    ckpt = load_checkpoint(random_checkpoint(tmp_path / "r.pt", layout, seed=3, agents=cfg.agents))

    class Trace:
        def __init__(self, policy) -> None:
            self.policy, self.items = policy, []

        def on_long_slot(self, record) -> None:
            st = self.policy.agents
            self.items += [st.cav_obs.copy(), st.cav_executed.copy(), np.asarray(record.controls.u_mps2).copy()]

        def on_short_slot(self, record) -> None:
            self.items.append(self.policy.agents.rsu_obs.copy())
            self.served = getattr(self, "served", 0) + int(self.policy.agents.rsu_obs[0, 0] == 1.0)

    runs = []
    for hidden in (8.0, 14.0):
        policy = CheckpointPolicy(ckpt, _base(cfg), cfg, 4)
        trace = Trace(policy)
        sim = CoSimulation(FakeBackend(two_worlds.world(hidden), road_m=10_000, n_lanes=3), rsus, cfg, policy, [trace])
        sim.run(2.5)
        hid = int(np.flatnonzero(sim.snapshot.ids == "hidden")[0])
        runs.append((trace.items, sim.snapshot.speed_mps[hid], policy.run_metrics(), trace.served))
    (a, va, act_a, served), (b, vb, _, _) = runs
    assert abs(va - vb) > 3.0, "the two worlds do differ"
    assert act_a["residual_mean_abs_mps2"] > 0.0, "the random actor did act"
    assert served > 0 or base == "none", "with requests (ttc), the RSU observed the vehicles it served"
    assert len(a) == len(b)
    for xa, xb in zip(a, b):
        np.testing.assert_array_equal(xa, xb)


def _cut_in_world():
    """A CAV at 12 m/s; an HDV 14 m ahead (centres) in the next lane at 11 m/s drifts in at 1 m/s from t = 0.5 s and,
    once in the lane, brakes at 3 m/s² down to 2 m/s."""
    from isac_cosim.traffic.fake import FakeVehicle

    def speed(t: float) -> float:
        return 11.0 if t < 2.5 else max(2.0, 11.0 - 3.0 * (t - 2.5))

    return [FakeVehicle("cav", True, x_m=0.0, lane=0, speed_mps=12.0),
            FakeVehicle("cutter", False, x_m=14.0, lane=1, speed_mps=11.0, speed_profile=speed,
                        lateral_speed_profile=lambda t: -1.0 if 0.5 <= t < 3.5 else 0.0)]


def _min_gap_under_push(a0: float, *sets: str) -> tuple[float, dict]:
    cfg = load_config(None, ["time.warmup_s=0", *sets])
    env = _FakeEnv(0.0, cfg, _base(cfg), world=_cut_in_world, duration_s=6.0)
    push = np.zeros((env.layout.n_cav, 2))
    push[:, 0] = a0
    gaps = []
    env.reset(0)
    while not env.finished:
        env.step(push, np.zeros((1, env.layout.rsu_act_dim)))
        snap = env.sim.snapshot
        cav = int(np.flatnonzero(snap.ids == "cav")[0])
        if snap.leader_index[cav] >= 0:
            gaps.append(float(snap.gap_m[cav]))
    act = env.activity.summary()
    env.close()
    assert gaps, "the cutter became the CAV's leader"
    return min(gaps), act


def test_an_adversarial_push_is_held_by_the_shield_on_a_scripted_cut_in(tmp_path):
    """The scripted cut-in with the CAV's residual at +1 (push) in every slot: the shielded residual keeps a positive
    gap (the shield cut the push), while the paper's unshielded direct action holding u = +1 m/s² (a₀ = 0) runs into
    the cutter, which shows the scene is dangerous."""
    gap, act = _min_gap_under_push(1.0)
    assert gap > 0.0 and act["shield_clip_rate"] > 0.0, (gap, act)
    direct, _ = _min_gap_under_push(0.0, "agents.cav_action=direct")
    assert direct <= 0.0, direct
