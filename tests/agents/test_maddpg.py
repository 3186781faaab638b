"""Two-time-scale MADDPG: transitions, targets, critic sizes, learning aids (pure torch, no SUMO)."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from tensordict import TensorDict

from agents.maddpg import AgentLayout, Maddpg, TransitionBuilder, context_tensor, nearest_neighbours, transition_bytes
from agents.networks import CONTEXT_CHANNELS, RunningNorm
from isac_cosim.config import load_config

torch.set_num_threads(1)

T = 2
"""Short-term slots per long-term slot in the scripted episode."""


def agents_config(*sets: str):
    return load_config(None, ["agents.hidden=[16,16]", "agents.batch_size=4", "agents.critic_neighbours=1",
                              *sets]).agents


def make_agent(cfg=None, n_cav: int = 3, n_rsu: int = 1, obs_dim: int = 3) -> Maddpg:
    lay = AgentLayout(n_cav=n_cav, n_rsu=n_rsu, cav_obs_dim=obs_dim, cav_act_dim=2, rsu_obs_dim=2, rsu_act_dim=2,
                      n_neighbours=(cfg or agents_config()).critic_neighbours, n_short=T)
    return Maddpg(lay, cfg or agents_config())


def scripted_step(t: int) -> tuple[TensorDict, torch.Tensor, torch.Tensor]:
    """Observation at time t of a scripted 6-step episode (3 long-term slots of T = 2) and the actions sent.

    Slot 0 lives throughout; slot 1 leaves the network at the end of long-term slot 1 (step 3); slot 2 is bound from
    long-term slot 1 on. Observation of slot i at t: [t, i, phase]; CAV action of slot i at t: [t, i]/100; RSU
    observation [t, 1], action [t, 0]/100."""
    mask = torch.tensor([[True, t < 4, t >= 2]])
    phase = t % T == 0
    obs = torch.tensor([[[float(t), float(i), float(phase)] for i in range(3)]]) * mask[..., None]
    pos = torch.tensor([[[0.0, 0.0], [5.0, 0.0], [30.0, 0.0]]]) * mask[..., None]
    td = TensorDict({"cav": TensorDict({"observation": obs, "mask": mask, "position": pos}, [1, 3]),
                     "rsu": TensorDict({"observation": torch.tensor([[[float(t), 1.0]]])}, [1, 1]),
                     "phase_long": torch.tensor([phase])}, [1])
    cav_a = torch.tensor([[[t, i] for i in range(3)]], dtype=torch.float32) / 100
    rsu_a = torch.tensor([[[t / 100, 0.0]]])
    return td, cav_a, rsu_a


def scripted_result(t: int) -> TensorDict:
    """The environment's answer to step t, as ``EnvPool`` gives it: the executed CAV actions (half the sent ones, as
    if a shield had cut them) on the ``long`` phase; on the steps that close a long-term slot (t odd) the reward
    100·t + i of each slot live when it opened, slot 0's risk term −1 in the first slot, slot 0 in a collision and
    slot 1 leaving in the second; RSU reward −t; the episode truncated after step 5."""
    nxt, _, _ = scripted_step(t + 1)
    opened = scripted_step(t - t % T)[0]["cav", "mask"]
    closes = t % T == T - 1
    _, sent, _ = scripted_step(t - t % T)
    nxt.set(("cav", "executed"), sent * 0.5)
    nxt.set(("cav", "risky"), torch.zeros(1, 3, dtype=torch.bool))
    nxt.set(("cav", "clipped"), torch.zeros(1, 3, dtype=torch.bool))
    nxt.set(("cav", "reward"), torch.tensor([[[100.0 * t + i] for i in range(3)]]) * (opened[..., None] & closes))
    terms = torch.zeros(1, 3, 4)
    if t == 1:
        terms[0, 0, 0] = -1.0
    nxt.set(("cav", "reward_terms"), terms)
    nxt.set(("cav", "terminated"), torch.tensor([[[t == 3], [False], [False]]]))
    nxt.set(("cav", "left"), torch.tensor([[[False], [t == 3], [False]]]))
    nxt.set(("rsu", "reward"), torch.tensor([[[-float(t)]]]))
    nxt.set("truncated", torch.tensor([t == 5]))
    nxt.set("closes_long", torch.tensor([closes]))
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


def test_long_term_transitions_take_the_executed_action_and_the_reward_after_the_step():
    """MODEL 14.1/14.2: one transition per CAV per long-term slot, with the executed (shielded) action, the reward the
    environment computed after the step, a collision as termination, and no transition for a CAV that left (nor for
    the slot the episode truncated); rare rows are marked."""
    got = run_scripted(make_agent())
    assert "cav_short" not in got, "no per-short-slot CAV rows"
    long, rsu = got["cav_long"], got["rsu"]
    assert long.batch_size[0] == 4
    own = long["observation"][:, 0, 3:]  # row 0 = the agent; channels 3: = its observation [t, i, phase]
    assert own[:, 0].tolist() == [0, 0, 2, 2] and own[:, 1].tolist() == [0, 1, 0, 2] and own[:, 2].all()
    assert long["next", "reward"].squeeze(-1).tolist() == [100, 101, 300, 302], "the closing step's reward, not a mean"
    torch.testing.assert_close(long["action"][:, 0], torch.tensor([[t / 200, i / 200] for t, i in
                                                                   [(0, 0), (0, 1), (2, 0), (2, 2)]]))
    assert long["next", "observation"][:, 0, 3].tolist() == [2, 2, 4, 4], "the state at τ + 1"
    assert long["next", "terminated"].squeeze(-1).tolist() == [False, False, True, False]
    assert long["rare"].tolist() == [True, False, True, False], "a risk term below 0, a collision"
    assert rsu.batch_size[0] == 6 and rsu["next", "reward"].squeeze(-1).tolist() == [0, -1, -2, -3, -4, -5]
    # the neighbour row: slot 0 and 1 are each other's nearest; slot 2 (x = 30) has slot 1 (x = 5) nearest
    ctx = long["observation"][:, 1]
    assert ctx[:, 0].tolist() == [1, 1, 1, 1] and ctx[:, 4].tolist() == [1, 0, 1, 1]
    assert ctx[:, 1].tolist() == pytest.approx([0.05, -0.05, 0.05, -0.25]), "relative x /100 m"


def test_rsu_transitions_arrive_once_per_long_term_slot_with_every_short_slot_row():
    """The builder returns the per-short-slot RSU transitions together on the step that closes the long-term slot (or
    truncates the episode), in step order, each RSU with its rotated context; with γ_short > 0 each row has the next
    short slot's context and the truncated step's rows are dropped."""
    for gamma in (0.0, 0.5):
        agent = make_agent(agents_config(f"agents.gamma_short={gamma}"), n_rsu=2)
        builder = TransitionBuilder(agent)
        counts = []
        got = []
        for t in range(6):
            obs, cav_a, _ = scripted_step(t)
            obs["rsu"] = TensorDict({"observation": torch.tensor([[[t, 0.0], [t, 1.0]]])}, [1, 2])
            rsu_a = torch.tensor([[[t, 0.0], [t, 1.0]]])
            builder.begin(obs, cav_a, rsu_a, bool(obs["phase_long"][0]), torch.tensor([True]))
            nxt = scripted_result(t)
            nxt["rsu"] = TensorDict({"observation": torch.tensor([[[t + 1, 0.0], [t + 1, 1.0]]]),
                                     "reward": torch.tensor([[[-t], [-t - 0.5]]])}, [1, 2])
            out = builder.end(nxt, nxt["truncated"])
            counts.append(out["rsu"].batch_size[0] if "rsu" in out else 0)
            if "rsu" in out:
                got.append(out["rsu"])
        rsu = torch.cat(got)
        steps = 6 if gamma == 0 else 5
        assert counts == ([0, 4, 0, 4, 0, 4] if gamma == 0 else [0, 4, 0, 4, 0, 2]), "per long-term slot"
        assert rsu["next", "reward"].squeeze(-1).tolist() == [r for t in range(steps) for r in (-t, -t - 0.5)]
        own = rsu["observation"][:, 0, CONTEXT_CHANNELS:]
        assert own.tolist() == [[t, i] for t in range(steps) for i in (0, 1)], "row 0 is the RSU itself"
        assert rsu["observation"][:, 1, CONTEXT_CHANNELS + 1].tolist() == [1, 0] * steps, "row 1: the other RSU"
        assert (rsu["observation"][..., :CONTEXT_CHANNELS] == torch.tensor([1.0, 0.0, 0.0])).all()
        assert rsu["action"][:, 0, 1].tolist() == [0.0, 1.0] * steps, "each RSU's own action first"
        assert rsu["action"][:, 1, 1].tolist() == [1.0, 0.0] * steps
        if gamma > 0:
            assert rsu["next", "observation"][:, 0, CONTEXT_CHANNELS].tolist() == [t + 1 for t in range(steps)
                                                                                  for _ in (0, 1)]
        else:
            assert ("next", "observation") not in rsu.keys(True)


def test_rare_transitions_go_to_their_own_stratum_and_fill_a_share_of_each_batch():
    agent = make_agent(agents_config("agents.rare_fraction=0.5"))
    learner = agent.learners["cav_long"]
    for _ in range(3):
        learner.add(run_scripted(agent)["cav_long"])
    learner.flush()
    assert len(learner.buffer) == 6 and len(learner.rare) == 6 and len(learner) == 12
    torch.manual_seed(0)
    batch = learner.sample()
    assert batch.batch_size[0] == 4
    assert batch["next", "reward"].squeeze(-1)[2:].tolist() in ([100, 300], [300, 100], [100, 100], [300, 300]), \
        "the second half comes from the rare stratum (slot 0's rows)"
    off = make_agent(agents_config("agents.rare_fraction=0"))
    assert off.learners["cav_long"].rare is None


def test_untrained_actors_output_exactly_zero():
    """MODEL 14.2: the last layer starts at zero, so an untrained residual policy is its base controller."""
    agent = make_agent(agents_config("agents.hidden=[32,32]"))
    obs = torch.randn(2, 3, 3) * 10
    cav, rsu = agent.act(obs, torch.ones(2, 3, dtype=torch.bool), torch.randn(2, 1, 2), True, explore=False)
    assert torch.equal(cav, torch.zeros_like(cav)) and torch.equal(rsu, torch.zeros_like(rsu))


def test_ou_exploration_is_correlated_across_long_term_slots_and_resets_for_free_slots():
    agent = make_agent(agents_config("agents.noise_std_start=0.2", "agents.noise_std_end=0.2",
                                     "agents.noise_theta=0.1"), n_cav=200)
    torch.manual_seed(0)
    obs = torch.zeros(1, 200, 3)
    live = torch.ones(1, 200, dtype=torch.bool)
    xs = []
    for _ in range(200):
        cav, _ = agent.act(obs, live, torch.zeros(1, 1, 2), True, explore=True)
        xs.append(cav[0, :, 0])
    x = torch.stack(xs[100:])  # stationary part
    assert float(x.std()) == pytest.approx(0.2, rel=0.1), "stationary std = σ"
    corr = float(torch.corrcoef(torch.stack([x[:-1].flatten(), x[1:].flatten()]))[0, 1])
    assert corr == pytest.approx(0.9, abs=0.03), "lag-one correlation 1 − θ"
    dead = live.clone()
    dead[0, :50] = False
    agent.act(obs, dead, torch.zeros(1, 1, 2), True, explore=True)
    assert not agent.ou[0, :50].any(), "a free slot's process restarts at 0"
    quiet, _ = agent.act(obs, live, torch.zeros(1, 1, 2), False, explore=True)
    assert not quiet.any(), "off the long phase the CAV actions are 0"


def test_free_slots_never_reach_a_buffer_and_absent_neighbours_are_zeroed():
    idx, valid = nearest_neighbours(torch.tensor([[[0.0, 0.0], [1.0, 0.0], [9.0, 0.0]]]),
                                    torch.tensor([[True, False, True]]), 3)
    assert idx[0, 0].tolist()[:1] == [2] and valid[0, 0].tolist() == [True, False, False], "padded to K"
    ctx = context_tensor(torch.ones(1, 3, 2), torch.zeros(1, 3, 2), torch.cat([torch.arange(3)[None, :, None], idx],
                                                                              -1), torch.cat(
        [torch.ones(1, 3, 1, dtype=torch.bool), valid], -1))
    assert not ctx[0, 0, 2:].any(), "invalid context rows are all zero"
    got = run_scripted(make_agent())
    assert (got["cav_long"]["observation"][:, 0, 0] == 1).all(), "every stored agent was live"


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
    assert sizes[16]["cav_long"] == 5 * (3 + 83 + 2)
    spec = make_agent(cfg, n_cav=300, obs_dim=83).learners["cav_long"].spec
    assert transition_bytes(dataclasses.replace(spec, gamma=0.0, obs_dim=83, act_dim=8)) == 4 * (5 * 86 + 5 * 8 + 1) + 2


def _batch(agent: Maddpg, name: str) -> TensorDict:
    learner = agent.learners[name]
    learner.add(run_scripted(agent)[name])
    learner.flush()
    torch.manual_seed(1)
    return learner.prepare(learner.sample(), None)


def test_gamma_zero_short_term_target_is_the_reward_and_long_term_uses_td0():
    agent = make_agent()
    short = agent.learners["rsu"]
    batch = _batch(agent, "rsu")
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
    assert not twin.learners["rsu"].td3, "γ = 0 learners do not bootstrap: no twin critics"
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
    actor = agent.actors["rsu"]
    before = [p.detach().clone() for p in actor.parameters()]
    for _ in range(4):
        agent.update(["rsu"])
    assert all(torch.equal(a, b) for a, b in zip(before, actor.parameters())), "no actor update during warm-up"
    for _ in range(8):
        agent.update(["rsu"])
    learner = agent.learners["rsu"]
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
    learner = agent.learners["rsu"]
    learner.flush()
    rewards = learner.buffer[:len(learner)]["next", "reward"]
    assert float(learner.reward_norm.std()) == pytest.approx(float(rewards.std()), rel=1e-5)
    raw = learner.sample()
    batch = learner.prepare(raw.clone(), None)
    torch.testing.assert_close(batch["next", "reward"], raw["next", "reward"] / rewards.std(), rtol=1e-5, atol=1e-6)
    obs = torch.randn(2, 1, 2) * 5 + 7
    agent.observe(torch.randn(2, 3, 3), torch.ones(2, 3, dtype=torch.bool), obs)
    norm = agent.obs_norm["rsu"]
    torch.testing.assert_close(norm.mean.float(), obs.reshape(-1, 2).mean(0), rtol=1e-5, atol=1e-5)
    batch = learner.prepare(raw.clone(), norm)
    torch.testing.assert_close(batch["observation"][..., 3:], norm.normalize(raw["observation"][..., 3:]))
    torch.testing.assert_close(batch["observation"][..., :3], raw["observation"][..., :3])
    plain = make_agent()
    _fill(plain)
    assert plain.learners["rsu"].reward_norm.count == 0, "off: no statistics, rewards unchanged"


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


def _randomise_last_layers(agent: Maddpg, seed: int = 0) -> None:
    g = torch.Generator().manual_seed(seed)
    for actor in agent.actors.values():
        last = [m for m in actor.modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():
            last.weight.copy_(torch.randn(last.weight.shape, generator=g) * 0.3)
            last.bias.copy_(torch.randn(last.bias.shape, generator=g) * 0.3)


def test_a_saved_policy_acts_like_the_agent_without_noise(tmp_path):
    """The evaluation checkpoint reproduces the agent's deterministic actions, observation normalisation included,
    and records the action settings (base policy, authority, shield); old formats are refused with a message."""
    from agents.checkpoint import action_settings, load_checkpoint, save_policy
    from isac_cosim.env.core import Layout
    from isac_cosim.errors import UserError

    cfg = agents_config("agents.normalize_observations=true", "agents.cav_action=direct", "agents.base_policy=ttc",
                        "agents.residual_up_mps2=0.7")
    agent = make_agent(cfg)
    _randomise_last_layers(agent)
    obs, _, _ = scripted_step(0)
    agent.observe(obs["cav", "observation"] * 3 + 1, obs["cav", "mask"], obs["rsu", "observation"] - 2)
    agent.observe(obs["cav", "observation"] - 4, obs["cav", "mask"], obs["rsu", "observation"] * 5)
    lay = Layout(n_cav=3, n_rsu=1, n_candidates=2, n_slots=0, cav_obs_dim=3, cav_act_dim=2, rsu_obs_dim=2,
                 rsu_act_dim=2)
    heads = agent.policy_heads()
    path = save_policy(tmp_path / "p.pt", lay, heads["hidden"], heads["cav"], heads["rsu"], action_settings(cfg),
                       heads["obs_norm"])
    ckpt = load_checkpoint(path)
    mask = torch.ones(1, 3, dtype=torch.bool)
    want_cav, want_rsu = agent.act(obs["cav", "observation"], mask, obs["rsu", "observation"], True, explore=False)
    assert want_cav.abs().sum() > 0, "randomised actors act"
    cav, rsu = ckpt.act(obs["cav", "observation"][0].numpy(), obs["rsu", "observation"][0].numpy())
    torch.testing.assert_close(torch.from_numpy(cav), want_cav[0])
    torch.testing.assert_close(torch.from_numpy(rsu), want_rsu[0])
    assert ckpt.action["cav_action"] == "direct" and ckpt.base_policy == "ttc"
    applied = ckpt.apply_action_mode(load_config(None, []))
    assert applied.agents.cav_action == "direct" and applied.agents.residual_up_mps2 == 0.7
    assert applied.agents.base_policy == "ttc"
    old = dict(torch.load(path, weights_only=False), format="isac-cosim/policy-v2")
    torch.save(old, tmp_path / "old.pt")
    with pytest.raises(UserError, match="policy-v2.*no longer supported"):
        load_checkpoint(tmp_path / "old.pt")


def test_action_penalty_pulls_the_actor_out_of_saturation():
    """λ·mean(z²) on the pre-tanh outputs: with it the actor's outputs shrink towards 0 (the controller, for a
    residual action); without it they do not. tanh(pre_activation) is the actor's action."""
    zs = {}
    for lam in (0.0, 10.0):
        torch.manual_seed(0)
        agent = make_agent(agents_config(f"agents.action_penalty={lam}", "agents.lr_actor=0.01"))
        _randomise_last_layers(agent, seed=1)
        _fill(agent)
        learner = agent.learners["cav_long"]
        learner.flush()
        batch = learner.prepare(learner.sample(), None)
        z0 = learner.pre_activation(batch).detach()
        own = batch.get("observation")[..., 0, 3:]
        assert torch.allclose(torch.tanh(z0), learner.actor_net(own).detach(), atol=1e-6)
        for _ in range(60):
            agent.update(["cav_long"])
        zs[lam] = (z0.abs().mean().item(), learner.pre_activation(batch).detach().abs().mean().item())
    assert zs[10.0][1] < 0.2 * zs[10.0][0], zs
    assert zs[0.0][1] > 2 * zs[10.0][1], zs
