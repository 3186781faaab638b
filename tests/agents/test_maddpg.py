"""Two-time-scale MADDPG: transitions, targets, critic sizes, learning aids (pure torch, no SUMO)."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from tensordict import TensorDict

from agents.maddpg import (AgentLayout, Maddpg, TransitionBuilder, context_tensor, nearest_neighbours,
                           transition_bytes)
from agents.networks import RunningNorm
from isac_cosim.config import load_config

torch.set_num_threads(1)

T = 2
"""Short-term slots per long-term slot in the scripted episode."""


def agents_config(*sets: str):
    return load_config(None, ["agents.hidden=[16,16]", "agents.batch_size=4", "agents.critic_neighbours=1",
                              *sets]).agents


def make_agent(cfg=None, n_cav: int = 3, n_rsu: int = 1, obs_dim: int = 3) -> Maddpg:
    lay = AgentLayout(n_cav=n_cav, n_rsu=n_rsu, cav_obs_dim=obs_dim, cav_act_dim=4, rsu_obs_dim=2, rsu_act_dim=2,
                      n_neighbours=(cfg or agents_config()).critic_neighbours, n_short=T)
    return Maddpg(lay, cfg or agents_config())


def scripted_step(t: int) -> tuple[TensorDict, torch.Tensor, torch.Tensor]:
    """Observation at time t of a scripted 6-step episode (3 long-term slots of T = 2) and the actions sent.

    Slot 0 lives throughout; slot 1 arrives (terminates) at the end of long-term slot 1 (steps 2, 3); slot 2 is
    bound from long-term slot 1 on. Observation of slot i at t: [t, i, phase]; reward of slot i for step t:
    100·t + i; CAV action of slot i at t: [t, i, 10t + i, −i]; RSU observation [t, 1], reward −t, action [t, 0]."""
    mask = torch.tensor([[True, t < 4, t >= 2]])
    phase = t % T == 0
    obs = torch.tensor([[[float(t), float(i), float(phase)] for i in range(3)]]) * mask[..., None]
    pos = torch.tensor([[[0.0, 0.0], [5.0, 0.0], [30.0, 0.0]]]) * mask[..., None]
    td = TensorDict({"cav": TensorDict({"observation": obs, "mask": mask, "position": pos}, [1, 3]),
                     "rsu": TensorDict({"observation": torch.tensor([[[float(t), 1.0]]])}, [1, 1]),
                     "phase_long": torch.tensor([phase])}, [1])
    cav_a = torch.tensor([[[t, i, 10 * t + i, -i] for i in range(3)]], dtype=torch.float32) / 100
    rsu_a = torch.tensor([[[t / 100, 0.0]]])
    return td, cav_a, rsu_a


def scripted_result(t: int) -> TensorDict:
    nxt, _, _ = scripted_step(t + 1)
    alive_before = scripted_step(t)[0]["cav", "mask"]
    nxt.set(("cav", "reward"), torch.tensor([[[100.0 * t + i] for i in range(3)]]) * alive_before[..., None])
    nxt.set(("cav", "terminated"), (alive_before & ~nxt["cav", "mask"])[..., None] & (t == 3))
    nxt.set(("rsu", "reward"), torch.tensor([[[-float(t)]]]))
    nxt.set("truncated", torch.tensor([t == 5]))
    return nxt


def run_scripted(agent: Maddpg) -> dict[str, list[TensorDict]]:
    builder = TransitionBuilder(agent)
    got: dict[str, list[TensorDict]] = {}
    for t in range(6):
        obs, cav_a, rsu_a = scripted_step(t)
        builder.begin(obs, cav_a, rsu_a, bool(obs["phase_long"][0]), torch.tensor([True]))
        nxt = scripted_result(t)
        for name, td in builder.end(nxt, nxt["truncated"]).items():
            got.setdefault(name, []).append(td)
    return {k: torch.cat(v) for k, v in got.items()}


def test_long_and_short_buffers_receive_the_right_transitions():
    got = run_scripted(make_agent())
    long, short, rsu = got["cav_long"], got["cav_short"], got["rsu"]
    # long-term: slots {0, 1} in slot 0, {0, 1, 2} in slot 1; slot 2's transitions (steps 4, 5) end by truncation
    assert long.batch_size[0] == 5
    own = long["observation"][:, 0, 3:]  # row 0 = the agent; channels 3: = its observation [t, i, phase]
    assert own[:, 0].tolist() == [0, 0, 2, 2, 2] and own[:, 1].tolist() == [0, 1, 0, 1, 2] and own[:, 2].all()
    mean_reward = [(100 * t0 + i + 100 * (t0 + 1) + i) / 2 for t0, i in [(0, 0), (0, 1), (2, 0), (2, 1), (2, 2)]]
    assert long["next", "reward"].squeeze(-1).tolist() == pytest.approx(mean_reward), "mean of the T slot rewards"
    torch.testing.assert_close(long["action"][:, 0], torch.tensor([[t / 100, i / 100] for t, i in
                                                                   [(0, 0), (0, 1), (2, 0), (2, 1), (2, 2)]]))
    assert long["next", "observation"][:, 0, 3].tolist() == [2, 2, 4, 0, 4], "next long-term slot (0: arrived)"
    assert long["next", "terminated"].squeeze(-1).tolist() == [False, False, False, True, False]
    # short-term (γ = 0): every live slot in every step, the request part of the action, no next state
    assert short.batch_size[0] == 2 + 2 + 3 + 3 + 2 + 2
    assert ("next", "observation") not in short.keys(True)
    assert short["next", "reward"].squeeze(-1).tolist() == [0, 1, 100, 101, 200, 201, 202, 300, 301, 302, 400, 402,
                                                            500, 502]
    torch.testing.assert_close(short["action"][:, 0], torch.tensor(
        [[(10 * t + i) / 100, -i / 100] for t, i in [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0), (2, 1), (2, 2), (3, 0),
                                                     (3, 1), (3, 2), (4, 0), (4, 2), (5, 0), (5, 2)]]))
    assert rsu.batch_size[0] == 6 and rsu["next", "reward"].squeeze(-1).tolist() == [0, -1, -2, -3, -4, -5]
    # the neighbour row: slot 0 and 1 are each other's nearest; slot 2 (x = 30) has slot 1 (x = 5) nearest
    ctx = long["observation"][:, 1]
    assert ctx[:, 0].tolist() == [1, 1, 1, 1, 1] and ctx[:, 4].tolist() == [1, 0, 1, 0, 1]
    assert ctx[:, 1].tolist() == pytest.approx([0.05, -0.05, 0.05, -0.05, -0.25]), "relative x /100 m"


def test_free_slots_never_reach_a_buffer_and_absent_neighbours_are_zeroed():
    idx, valid = nearest_neighbours(torch.tensor([[[0.0, 0.0], [1.0, 0.0], [9.0, 0.0]]]),
                                    torch.tensor([[True, False, True]]), 3)
    assert idx[0, 0].tolist()[:1] == [2] and valid[0, 0].tolist() == [True, False, False], "padded to K"
    ctx = context_tensor(torch.ones(1, 3, 2), torch.zeros(1, 3, 2), torch.cat([torch.arange(3)[None, :, None], idx],
                                                                              -1), torch.cat(
        [torch.ones(1, 3, 1, dtype=torch.bool), valid], -1))
    assert not ctx[0, 0, 2:].any(), "invalid context rows are all zero"
    got = run_scripted(make_agent())
    assert (got["cav_short"]["observation"][:, 0, 0] == 1).all(), "every stored agent was live"


def test_nearest_neighbours_match_brute_force():
    g = torch.Generator().manual_seed(0)
    pos = torch.rand(2, 40, 2, generator=g) * 500
    alive = torch.rand(2, 40, generator=g) > 0.3
    idx, valid = nearest_neighbours(pos, alive, 4)
    for w in range(2):
        for i in range(40):
            others = [j for j in range(40) if j != i and alive[w, j]]
            want = sorted(others, key=lambda j: float((pos[w, j] - pos[w, i]).norm()))[:4]
            assert idx[w, i][valid[w, i]].tolist() == want


def test_critic_input_size_does_not_grow_with_the_number_of_agents():
    cfg = agents_config("agents.critic_neighbours=4")
    sizes = {n: {k: v.critic_in_features for k, v in make_agent(cfg, n_cav=n, obs_dim=83).learners.items()}
             for n in (16, 100, 300)}
    assert sizes[16] == sizes[100] == sizes[300]
    assert sizes[16]["cav_short"] == 5 * (3 + 83 + 2)
    spec = make_agent(cfg, n_cav=300, obs_dim=83).learners["cav_short"].spec
    assert transition_bytes(dataclasses.replace(spec, obs_dim=83, act_dim=8)) == 4 * (5 * 86 + 5 * 8 + 1) + 2


def _batch(agent: Maddpg, name: str) -> TensorDict:
    learner = agent.learners[name]
    learner.add(run_scripted(agent)[name])
    learner.flush()
    torch.manual_seed(1)
    return learner.prepare(learner.buffer.sample(), None)


def test_gamma_zero_short_term_target_is_the_reward_and_long_term_uses_td0():
    agent = make_agent()
    short = agent.learners["cav_short"]
    batch = _batch(agent, "cav_short")
    _, meta = short._value_loss(batch)
    assert torch.equal(meta["target_value"], batch["next", "reward"].squeeze(-1)), "γ = 0: y = r"
    long = agent.learners["cav_long"]
    batch = _batch(agent, "cav_long")
    _, meta = long._value_loss(batch)
    loss = long.loss
    with torch.no_grad(), loss.target_actor_network_params.to_module(loss.actor_network):
        nxt = TensorDict({"observation": batch["next", "observation"]}, batch.batch_size)
        a_next = loss.actor_network(nxt)["action"]
    with torch.no_grad(), loss.target_value_network_params.to_module(loss.value_network):
        q_next = loss.value_network.module(batch["next", "observation"], a_next).squeeze(-1)
    gamma = agent.cfg.gamma_long
    want = batch["next", "reward"].squeeze(-1) + gamma * (~batch["next", "terminated"].squeeze(-1)) * q_next
    torch.testing.assert_close(meta["target_value"], want)


def test_the_actor_gradient_flows_only_through_the_own_action():
    agent = make_agent()
    critic = agent.learners["cav_long"].loss.value_network.module
    obs = torch.randn(4, 2, 3 + 3)
    obs[..., 0] = 1.0
    action = torch.randn(4, 2, 2, requires_grad=True)
    critic(obs, action).sum().backward()
    assert action.grad[:, 0].abs().sum() > 0 and not action.grad[:, 1].any()


def _fill(agent: Maddpg) -> None:
    for _ in range(3):
        for name, td in run_scripted(agent).items():
            agent.learners[name].add(td)


def test_twin_critics_and_target_smoothing_switch_to_td3():
    plain = make_agent()
    assert not plain.learners["cav_long"].td3
    twin = make_agent(agents_config("agents.twin_critics=true"))
    loss = twin.learners["cav_long"].loss
    assert twin.learners["cav_long"].td3 and loss.num_qvalue_nets == 2
    assert next(iter(loss.qvalue_network_params.values(True, True))).shape[0] == 2, "two critics"
    assert not twin.learners["cav_short"].td3, "γ = 0 learners do not bootstrap: no twin critics"
    smooth = make_agent(agents_config("agents.target_noise=0.3", "agents.target_noise_clip=0.4"))
    loss = smooth.learners["cav_long"].loss
    assert smooth.learners["cav_long"].td3 and loss.num_qvalue_nets == 1
    assert loss.policy_noise == 0.3 and loss.noise_clip == 0.4
    _fill(twin)
    out = twin.update(["cav_long"])
    assert set(out["cav_long"]) >= {"loss_value", "loss_actor", "q"}


def test_delayed_actor_updates_and_critic_warmup():
    agent = make_agent(agents_config("agents.actor_delay=3", "agents.critic_warmup_updates=4"))
    _fill(agent)
    actor = agent.actors["cav_short"]
    before = [p.detach().clone() for p in actor.parameters()]
    for _ in range(4):
        agent.update(["cav_short"])
    assert all(torch.equal(a, b) for a, b in zip(before, actor.parameters())), "no actor update during warm-up"
    for _ in range(8):
        agent.update(["cav_short"])
    learner = agent.learners["cav_short"]
    assert learner.updates == 12 and learner.actor_updates == len([u for u in range(5, 13) if u % 3 == 0])
    assert not all(torch.equal(a, b) for a, b in zip(before, actor.parameters()))


def test_hard_and_soft_target_updates():
    hard = make_agent(agents_config("agents.target_update=hard", "agents.target_update_every=3"))
    soft = make_agent(agents_config("agents.target_update=soft", "agents.tau=0.5"))
    for agent in (hard, soft):
        _fill(agent)
    loss = hard.learners["cav_long"].loss

    def target():
        return next(iter(loss.target_value_network_params.values(True, True))).clone()

    t0 = target()
    for k in range(3):
        hard.update(["cav_long"])
        assert torch.equal(target(), t0), f"unchanged before the copy (update {k + 1})"
    hard.update(["cav_long"])
    assert torch.equal(target(), next(iter(loss.value_network_params.values(True, True)))), "copied"
    sl = soft.learners["cav_long"].loss
    s0 = next(iter(sl.target_value_network_params.values(True, True))).clone()
    soft.update(["cav_long"])
    assert not torch.equal(next(iter(sl.target_value_network_params.values(True, True))), s0)


def test_reward_and_observation_normalisation():
    agent = make_agent(agents_config("agents.normalize_rewards=true", "agents.normalize_observations=true"))
    _fill(agent)
    learner = agent.learners["cav_short"]
    learner.flush()
    rewards = learner.buffer[:len(learner)]["next", "reward"]
    assert float(learner.reward_norm.std()) == pytest.approx(float(rewards.std()), rel=1e-5)
    raw = learner.buffer.sample()
    batch = learner.prepare(raw.clone(), None)
    torch.testing.assert_close(batch["next", "reward"], raw["next", "reward"] / rewards.std(), rtol=1e-5, atol=1e-6)
    obs = torch.randn(2, 3, 3) * 5 + 7
    agent.observe(obs, torch.ones(2, 3, dtype=torch.bool), torch.randn(2, 1, 2))
    norm = agent.obs_norm["cav"]
    torch.testing.assert_close(norm.mean.float(), obs.reshape(-1, 3).mean(0), rtol=1e-5, atol=1e-5)
    batch = learner.prepare(raw.clone(), norm)
    torch.testing.assert_close(batch["observation"][..., 3:], norm.normalize(raw["observation"][..., 3:]))
    torch.testing.assert_close(batch["observation"][..., :3], raw["observation"][..., :3])
    plain = make_agent()
    _fill(plain)
    assert plain.learners["cav_short"].reward_norm.count == 0, "off: no statistics, rewards unchanged"


def test_running_norm_matches_batch_statistics():
    g = torch.Generator().manual_seed(3)
    x = torch.randn(1000, 4, generator=g) * torch.tensor([1.0, 2.0, 3.0, 0.5]) + 4
    norm = RunningNorm(4)
    for chunk in x.split(77):
        norm.update(chunk)
    torch.testing.assert_close(norm.mean.float(), x.mean(0), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(norm.std().float(), x.std(0), rtol=1e-5, atol=1e-5)


def test_exploration_noise_decays_and_is_off_for_deterministic_actions():
    agent = make_agent(agents_config("agents.noise_std_start=0.5", "agents.noise_std_end=0.1",
                                     "agents.noise_decay_steps=4"))
    obs, cav_a, _ = scripted_step(0)
    args = (obs["cav", "observation"], obs["cav", "mask"], obs["rsu", "observation"], True)
    a1, _ = agent.act(*args, explore=False)
    a2, _ = agent.act(*args, explore=False)
    assert torch.equal(a1, a2)
    n1, _ = agent.act(*args, explore=True)
    assert not torch.equal(n1, a1) and n1.abs().max() <= 1.0
    sigmas = []
    for _ in range(6):
        sigmas.append(agent.noise_std)
        agent.step_noise()
    assert sigmas == pytest.approx([0.5, 0.4, 0.3, 0.2, 0.1, 0.1])
    with pytest.raises(Exception, match="noise_std_end"):
        make_agent(agents_config("agents.noise_std_start=0.1", "agents.noise_std_end=0.2"))


def test_a_saved_policy_acts_like_the_agent_without_noise(tmp_path):
    """The evaluation checkpoint reproduces the agent's deterministic actions, observation normalisation included,
    records the action mode, and still loads v1 checkpoints (which carry no mode)."""
    from agents.checkpoint import load_checkpoint, random_checkpoint, save_policy
    from isac_cosim.env.core import Layout

    cfg = agents_config("agents.normalize_observations=true", "agents.cav_action=direct")
    agent = make_agent(cfg)
    obs, _, _ = scripted_step(0)
    agent.observe(obs["cav", "observation"] * 3 + 1, obs["cav", "mask"], obs["rsu", "observation"] - 2)
    agent.observe(obs["cav", "observation"] - 4, obs["cav", "mask"], obs["rsu", "observation"] * 5)
    lay = Layout(n_cav=3, n_rsu=1, n_candidates=2, n_slots=0, cav_obs_dim=3, cav_act_dim=4, rsu_obs_dim=2,
                 rsu_act_dim=2)
    heads = agent.policy_heads()
    path = save_policy(tmp_path / "p.pt", lay, heads["hidden"], heads["cav"], heads["rsu"], cfg.cav_action,
                       cfg.residual_accel_mps2, heads["obs_norm"])
    ckpt = load_checkpoint(path)
    mask = torch.ones(1, 3, dtype=torch.bool)
    want_cav, want_rsu = agent.act(obs["cav", "observation"], mask, obs["rsu", "observation"], True, explore=False)
    cav, rsu = ckpt.act(obs["cav", "observation"][0].numpy(), obs["rsu", "observation"][0].numpy())
    torch.testing.assert_close(torch.from_numpy(cav), want_cav[0])
    torch.testing.assert_close(torch.from_numpy(rsu), want_rsu[0])
    assert ckpt.cav_action == "direct" and ckpt.residual_accel_mps2 == cfg.residual_accel_mps2
    old = load_checkpoint(random_checkpoint(tmp_path / "v1.pt", lay))
    assert old.cav_action is None
    base = load_config(None, ["agents.cav_action=residual"])
    assert old.apply_action_mode(base) is base and ckpt.apply_action_mode(base).agents.cav_action == "direct"


def test_action_penalty_pulls_the_actor_out_of_saturation():
    """λ·mean(z²) on the pre-tanh outputs: with it the actor's outputs shrink towards 0 (the controller, for a
    residual action); without it they do not. tanh(pre_activation) is the actor's action."""
    zs = {}
    for lam in (0.0, 10.0):
        torch.manual_seed(0)
        agent = make_agent(agents_config(f"agents.action_penalty={lam}", "agents.lr_actor=0.01"))
        _fill(agent)
        learner = agent.learners["cav_long"]
        learner.flush()
        batch = learner.prepare(learner.buffer.sample(), None)
        z0 = learner.pre_activation(batch).detach()
        own = batch.get("observation")[..., 0, 3:]
        assert torch.allclose(torch.tanh(z0), learner.actor_net(own).detach(), atol=1e-6)
        for _ in range(60):
            agent.update(["cav_long"])
        zs[lam] = (z0.abs().mean().item(), learner.pre_activation(batch).detach().abs().mean().item())
    assert zs[10.0][1] < 0.2 * zs[10.0][0], zs
    assert zs[0.0][1] > 2 * zs[10.0][1], zs
