"""The request learner's agent side (MODEL 14.4, ``agents/maddpg.py`` ``cav_req``; pure torch, no SUMO): a zero
actor at start, one transition per CAV per long-term slot with the reward of the closing step, and a γ = 0 DDPG that
learns a reward that depends on its action."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from tensordict import TensorDict
from test_maddpg import agents_config, make_agent, scripted_result, scripted_step

from agents.maddpg import TransitionBuilder

torch.set_num_threads(1)
C = 3


def request_agent(cfg=None):
    agent = make_agent(cfg)
    lay = dataclasses.replace(agent.lay, n_candidates=C)
    return type(agent)(lay, cfg or agents_config())


def test_an_untrained_request_actor_is_zero_and_explores_only_live_slots_on_the_long_phase():
    agent = request_agent()
    obs, _, _ = scripted_step(4)  # slot 1 has left
    mask = obs["cav", "mask"]
    zero = agent.act_requests(obs["cav", "observation"], mask, True, explore=False)
    assert zero.shape == (1, 3, C) and not zero.any()
    noisy = agent.act_requests(obs["cav", "observation"], mask, True, explore=True)
    assert noisy[0, 0].any() and not noisy[0, 1].any()
    assert not agent.act_requests(obs["cav", "observation"], mask, False, explore=True).any(), "short phase: 0"


def test_request_transitions_take_the_closing_steps_request_reward():
    agent = request_agent()
    builder = TransitionBuilder(agent)
    got = []
    for t in range(6):
        obs, cav_a, rsu_a = scripted_step(t)
        req = torch.arange(3 * C, dtype=torch.float32).reshape(1, 3, C) / 100 + t
        builder.begin(obs, cav_a, rsu_a, bool(obs["phase_long"][0]), torch.tensor([True]), req)
        nxt = scripted_result(t)
        nxt.set(("cav", "request_reward"), nxt["cav", "reward"] / 1000)
        got += [td for name, td in builder.end(nxt, nxt["truncated"]).items() if name == "cav_req"]
    td = torch.cat(got)
    assert td.batch_size[0] == 4, "slots 0, 1 in the first long-term slot; 0, 2 in the second (1 left); none truncated"
    assert td["next", "reward"].squeeze(-1).tolist() == pytest.approx([0.1, 0.101, 0.3, 0.302])
    assert td["action"][:, 0, 0].tolist() == pytest.approx([0.0, 0.03, 2.0, 2.06]), "the residuals of the long phase"
    assert td["observation"].shape[1] == 1, "the CAV's own row, no context"


def test_the_request_ddpg_learns_a_reward_that_depends_on_its_action():
    """Reward r = a₀ − a₁ on random observations: after a few hundred γ = 0 updates the actor's a₀ rises and a₁
    falls from their zero start."""
    cfg = agents_config("agents.batch_size=32", "agents.lr_actor=2e-3", "agents.lr_critic=2e-3")
    agent = request_agent(cfg)
    learner = agent.learners["cav_req"]
    g = torch.Generator().manual_seed(0)
    n = 512
    obs = torch.randn(n, 1, 3 + 3, generator=g)
    obs[..., 0] = 1.0
    act = torch.rand(n, 1, C, generator=g) * 2 - 1
    reward = (act[:, 0, 0] - act[:, 0, 1]).unsqueeze(-1)
    term = torch.zeros(n, 1, dtype=torch.bool)
    learner.add(TensorDict({"observation": obs, "action": act, ("next", "reward"): reward,
                            ("next", "terminated"): term, ("next", "done"): term.clone()}, [n]))
    for _ in range(100):
        agent.update(["cav_req"])
    a = agent.actors["cav_req"](obs[:, 0, 3:])
    assert learner.updates == 100
    assert a[:, 0].mean() > 0.3 and a[:, 1].mean() < -0.3, a.mean(0)
