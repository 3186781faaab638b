"""Benchmark the MADDPG trainer against its references, in the same run.

1. Environment steps/s on the training path against raw ``CoSimulation.step`` (paper scale: urban_4lane high
   density with ``paper.yaml``, ~300 vehicles; ``--quick``: tiny). The training path per short-term slot is the
   trainer's: ``EnvPool.step`` (``IsacTorchEnv.step`` in process) on the base policy ``random`` (the same requests
   and radio plans as the ``CoSimulation`` reference, which runs ``random`` itself), the :class:`TransitionBuilder`
   (context gather, executed actions, the two time scales) and the replay-buffer insertions. The actions are
   prepared outside the timing (zero CAV residuals, uniform random RSU residuals) so that the workload is the
   co-simulation's; the actors' forward pass with exploration (paper-sized networks) is timed separately and
   reported as the "with policy" figure. The reference is built as ``isac-cosim run`` builds it, with the
   scenario's road map (road-constrained tracks, as the environment has them; before 2026-12-23 it had none, so
   it was cheaper than the co-simulation the training path runs). Goal: training-path steps/s ≥ 0.8× the
   co-simulation's.
2. MADDPG updates/s with the paper's networks (2 hidden layers 512, 256, ReLU, Adam, minibatch 64, d and a from
   the environment layout) at N = 16, 100 and 300 CAV agents, on synthetic transitions: our CAV update (the
   long-term CAV learner, one minibatch) and the full round (+ the RSU learner), against TorchRL's own
   MADDPG recipe (``sota-implementations/multiagent/maddpg_iddpg.py``: ``MultiAgentMLP`` actor with shared
   parameters and ``TanhDelta``, centralised ``MultiAgentMLP`` critic, ``DDPGLoss`` + TD(0), ``SoftUpdate``, one
   Adam, gradient clipping), rebuilt here from TorchRL components with the same layer sizes, updating one group of
   N agents on minibatches of 64 joint transitions. Goal: ours ≥ 1.0× the recipe at N = 100. The round with the
   request learner (``cav_req``, MODEL 14.4) is timed beside it (issue 20's goal: its cost ≤ 2× the round without).
   Our minibatch holds 64 *agent* transitions, the recipe's 64 joint ones (64·N agent rows), so the script also
   reports ours at a minibatch of 64·N agent transitions (equal agent samples per update; full runs only).
3. Replay memory per stored transition and at the default buffer sizes (``agents.buffer_long``, ``buffer_rare``,
   ``buffer_short``), measured from filled storages.

    python scripts/bench_train.py [--quick] [--json OUT]
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

from isac_cosim.testing import bench
from isac_cosim.threads import pin_threads

pin_threads()

import numpy as np  # noqa: E402
import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
URBAN = REPO / "sumo_scenarios" / "urban_4lane"
TINY = REPO / "sumo_scenarios" / "tiny" / "tiny.sumocfg"


def env_config(quick: bool, warmup_s: float, duration_s: float):
    from isac_cosim.config import load_config

    sets = [f"time.warmup_s={warmup_s}", f"time.duration_s={duration_s}", "agents.base_policy=random"]
    return load_config(None if quick else URBAN / "paper.yaml", sets)


def scenario(quick: bool) -> Path:
    return TINY if quick else URBAN / "urban_4lane.sumocfg"


# ---------------------------------------------------------------------------------------------- 1. environment
def time_training_path(quick: bool, cfg, seconds: float, repeats: int) -> tuple[list[float], list[float], int]:
    """(training-path s per simulated second, policy forward s per simulated second, agents)."""
    from agents.maddpg import AgentLayout, Maddpg, TransitionBuilder
    from agents.policy import make_base_policy
    from agents.training.envpool import EnvPool
    from isac_cosim.env.core import EnvCore

    probe = EnvCore(scenario(quick), cfg, base_policy=make_base_policy(cfg))
    lay = probe.layout
    pool = EnvPool(scenario(quick), cfg, 1, n_cav_slots=lay.n_cav)
    agent = Maddpg(AgentLayout.of(lay, cfg.agents, cfg.time.short_slots), cfg.agents)
    builder = TransitionBuilder(agent)
    rng = np.random.default_rng(0)
    obs = pool.reset([cfg.seed])
    steps = int(round(seconds / (probe.run.long_slot_s / cfg.time.short_slots)))
    active = torch.ones(1, dtype=torch.bool)
    env_times, act_times = [], []
    for k in range(repeats + 1):
        spent = acted = 0.0
        for _ in range(steps):
            phase = bool(obs["phase_long"][0])
            cav_a = torch.zeros((1, lay.n_cav, lay.cav_act_dim))
            rsu_a = torch.from_numpy(rng.uniform(-1, 1, (1, lay.n_rsu, lay.rsu_act_dim)).astype(np.float32))
            t0 = time.perf_counter()
            agent.act(obs["cav", "observation"], obs["cav", "mask"], obs["rsu", "observation"], phase, explore=True)
            t1 = time.perf_counter()
            builder.begin(obs, cav_a, rsu_a, phase, active)
            nxt = pool.step(cav_a, rsu_a)
            for name, td in builder.end(nxt, nxt["truncated"]).items():
                agent.learners[name].add(td)
            obs = nxt.select("cav", "rsu", "phase_long")
            t2 = time.perf_counter()
            spent += t2 - t1
            acted += t1 - t0
        if k:
            env_times.append(spent / seconds)
            act_times.append(acted / seconds)
    pool.close()
    return env_times, act_times, lay.n_cav + lay.n_rsu


# ---------------------------------------------------------------------------------------------- 2. updates
def dims(quick_cfg) -> dict:
    from isac_cosim.env.core import layout_dims

    return layout_dims(quick_cfg)


def synthetic_agent(n_cav: int, d: dict, n_rsu: int, batch: int, capacity: int = 4096, requests: bool = False):
    """Our agent at N CAVs with its buffers filled with random (valid) transitions; ``requests``: with the request
    learner (``cav_req``, MODEL 14.4, C = ``agents.n_candidates`` residuals)."""
    from tensordict import TensorDict

    from agents.maddpg import AgentLayout, Maddpg
    from isac_cosim.config import load_config

    cfg = load_config(None, [f"agents.batch_size={batch}", f"agents.buffer_long={capacity}",
                             f"agents.buffer_short={capacity}"]).agents
    lay = AgentLayout(n_cav, n_rsu, d["cav_obs_dim"], d["cav_act_dim"], d["rsu_obs_dim"], d["rsu_act_dim"],
                      cfg.critic_neighbours, 10, d["n_candidates"] if requests else 0)
    agent = Maddpg(lay, cfg)
    g = torch.Generator().manual_seed(0)
    for learner in agent.learners.values():
        s = learner.spec
        n = capacity
        obs = torch.randn(n, s.n_rows, 3 + s.obs_dim, generator=g)
        obs[..., 0] = 1.0
        data = {"observation": obs, "action": torch.rand(n, s.n_rows, s.act_dim, generator=g) * 2 - 1,
                ("next", "reward"): torch.randn(n, 1, generator=g),
                ("next", "done"): torch.zeros(n, 1, dtype=torch.bool),
                ("next", "terminated"): torch.zeros(n, 1, dtype=torch.bool)}
        if s.bootstrapped:
            data[("next", "observation")] = obs.roll(1, 0)
        learner.add(TensorDict(data, batch_size=[n]))
        learner.flush()
    return agent


def recipe(n_agents: int, obs_dim: int, act_dim: int, batch: int, capacity: int = 512):
    """TorchRL's multi-agent DDPG recipe (maddpg_iddpg.py, MADDPG variant) with our layer sizes; returns update()."""
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule
    from torch import nn
    from torchrl.data import Bounded, Composite, LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.data.replay_buffers.samplers import RandomSampler
    from torchrl.modules import ProbabilisticActor, TanhDelta, ValueOperator
    from torchrl.modules.models.multiagent import MultiAgentMLP
    from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

    cells = [512, 256]
    actor_net = MultiAgentMLP(n_agent_inputs=obs_dim, n_agent_outputs=act_dim, n_agents=n_agents, centralized=False,
                              share_params=True, num_cells=cells, activation_class=nn.ReLU)
    spec = Composite(agents=Composite(action=Bounded(-1.0, 1.0, (n_agents, act_dim)), shape=(n_agents,)))
    policy = ProbabilisticActor(TensorDictModule(actor_net, in_keys=[("agents", "observation")],
                                                 out_keys=[("agents", "param")]),
                                spec=spec, in_keys=[("agents", "param")], out_keys=[("agents", "action")],
                                distribution_class=TanhDelta,
                                distribution_kwargs={"low": -torch.ones(act_dim), "high": torch.ones(act_dim)},
                                return_log_prob=False)
    critic_net = MultiAgentMLP(n_agent_inputs=obs_dim + act_dim, n_agent_outputs=1, n_agents=n_agents,
                               centralized=True, share_params=True, num_cells=cells, activation_class=nn.ReLU)
    value = ValueOperator(critic_net, in_keys=[("agents", "observation"), ("agents", "action")],
                          out_keys=[("agents", "state_action_value")])
    loss = DDPGLoss(actor_network=policy, value_network=value, delay_value=True)
    loss.set_keys(state_action_value=("agents", "state_action_value"), reward=("agents", "reward"),
                  done=("agents", "done"), terminated=("agents", "terminated"))
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.95)
    target = SoftUpdate(loss, eps=0.99)
    optim = torch.optim.Adam(loss.parameters(), 1e-4)
    g = torch.Generator().manual_seed(0)
    n = capacity
    agents = {"observation": torch.randn(n, n_agents, obs_dim, generator=g),
              "action": torch.rand(n, n_agents, act_dim, generator=g) * 2 - 1}
    nxt = {"observation": torch.randn(n, n_agents, obs_dim, generator=g),
           "reward": torch.randn(n, n_agents, 1, generator=g),
           "done": torch.zeros(n, n_agents, 1, dtype=torch.bool),
           "terminated": torch.zeros(n, n_agents, 1, dtype=torch.bool)}
    data = TensorDict({"agents": TensorDict(agents, [n, n_agents]),
                       "next": {"agents": TensorDict(nxt, [n, n_agents])}}, batch_size=[n])
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(n), sampler=RandomSampler(), batch_size=batch)
    rb.extend(data)

    def update() -> None:
        sub = rb.sample()
        vals = loss(sub)
        (vals["loss_actor"] + vals["loss_value"]).backward()
        torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
        optim.step()
        optim.zero_grad()
        target.step()

    return update


def rate(fn, seconds: float, min_calls: int = 3) -> float:
    """Calls per second of ``fn`` over about ``seconds`` (after one untimed call)."""
    fn()
    calls, t0 = 0, time.perf_counter()
    while calls < min_calls or time.perf_counter() - t0 < seconds:
        fn()
        calls += 1
    return calls / (time.perf_counter() - t0)


def bench_updates(ns: list[int], seconds: float, rounds: int, equal_samples: bool) -> dict:
    from isac_cosim.config import load_config

    d = dims(load_config(None, []))
    out: dict = {"obs_dim": d["cav_obs_dim"], "act_dim": d["cav_act_dim"], "hidden": [512, 256], "minibatch": 64}
    for n in ns:
        ours = synthetic_agent(n, d, 4, 64)
        with_req = synthetic_agent(n, d, 4, 64, requests=True)
        rec = recipe(n, d["cav_obs_dim"], d["cav_act_dim"], 64)
        cav, full, req, theirs = [], [], [], []
        for _ in range(rounds):
            cav.append(rate(lambda a=ours: a.update(["cav_long"]), seconds))
            full.append(rate(lambda a=ours: a.update(["cav_long", "rsu"]), seconds))
            req.append(rate(lambda a=with_req: a.update(["cav_long", "rsu", "cav_req"]), seconds))
            theirs.append(rate(rec, seconds))
        row = {"ours_cav_updates_per_s": statistics.median(cav), "ours_round_updates_per_s": statistics.median(full),
               "ours_round_with_requests_updates_per_s": statistics.median(req),
               "round_cost_with_requests": bench.median_ratio(full, req),
               "recipe_updates_per_s": statistics.median(theirs),
               "ratio_cav": bench.median_ratio(cav, theirs), "ratio_round": bench.median_ratio(full, theirs),
               "critic_inputs_ours": ours.learners["cav_long"].critic_in_features,
               "critic_inputs_recipe": n * (d["cav_obs_dim"] + d["cav_act_dim"])}
        if equal_samples:
            big = synthetic_agent(n, d, 4, 64 * n, capacity=max(4096, 64 * n))
            row["ours_cav_updates_per_s_batch_64N"] = rate(lambda a=big: a.update(["cav_long"]), seconds)
            row["ratio_cav_batch_64N"] = row["ours_cav_updates_per_s_batch_64N"] / row["recipe_updates_per_s"]
        out[str(n)] = row
        print(f"N = {n:3d}: ours CAV {row['ours_cav_updates_per_s']:7.1f}/s, full round "
              f"{row['ours_round_updates_per_s']:6.1f}/s, recipe {row['recipe_updates_per_s']:6.2f}/s -> "
              f"× {row['ratio_cav']:.1f} (round × {row['ratio_round']:.1f}); round with the request learner "
              f"{row['ours_round_with_requests_updates_per_s']:6.1f}/s (cost × {row['round_cost_with_requests']:.2f})"
              + (f"; ours at minibatch 64·N: {row['ours_cav_updates_per_s_batch_64N']:.2f}/s "
                 f"(× {row['ratio_cav_batch_64N']:.2f})" if equal_samples else ""), flush=True)
    return out


# ---------------------------------------------------------------------------------------------- 3. memory
def bench_memory() -> dict:
    from isac_cosim.config import load_config

    d = dims(load_config(None, []))
    agent = synthetic_agent(300, d, 4, 64, capacity=2048)
    out: dict = {}
    defaults = load_config(None, []).agents
    paper = {"cav_long": defaults.buffer_long + defaults.buffer_rare, "rsu": defaults.buffer_short}
    total = 0.0
    for name, learner in agent.learners.items():
        stored = learner.buffer.storage._storage
        nbytes = sum(t.numel() * t.element_size() for t in stored.values(True, True))
        per = nbytes / len(learner)
        out[name] = {"bytes_per_transition": per, "paper_capacity": paper[name],
                     "paper_gb": per * paper[name] / 1e9}
        total += per * paper[name] / 1e9
        print(f"{name:9s}: {per:7.0f} B per transition; {paper[name]:>9,d} transitions = "
              f"{per * paper[name] / 1e9:.2f} GB")
    out["paper_total_gb"] = total
    print(f"replay memory at the default sizes: {total:.2f} GB (independent of N: per-agent transitions)")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = bench.parser(__doc__, "tiny scenario, short windows (CI smoke)")
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per environment window")
    bench.add_repeats(ap, "environment windows per round (median)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of each comparison; ratios are per round, then "
                    "the median")
    bench.add_json(ap)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    import logging

    import torchrl  # noqa: F401  (configures its logger on import; quieten it afterwards)

    logging.getLogger("torchrl").setLevel(logging.WARNING)
    quick = args.quick
    seconds, repeats, rounds, warm = (0.5, 1, 1, 8.0) if quick else (args.seconds, args.repeats, args.rounds, 120.0)
    cfg = env_config(quick, warm, seconds * (repeats + 2) + 1.0)
    result: dict = {"quick": quick, "scenario": str(scenario(quick)), "torch_threads": torch.get_num_threads()}
    per_round: dict[str, list[float]] = {"cosim": [], "train_env": [], "policy": []}
    agents = 0
    for k in range(rounds):
        per_round["cosim"].append(statistics.median(bench.cosim_window_s(scenario(quick), cfg, seconds, repeats)))
        env_t, act_t, agents = time_training_path(quick, cfg, seconds, repeats)
        per_round["train_env"].append(statistics.median(env_t))
        per_round["policy"].append(statistics.median(act_t))
        print(f"round {k + 1}/{rounds}: CoSimulation {per_round['cosim'][-1] * 1e3:.1f}, training path "
              f"{per_round['train_env'][-1] * 1e3:.1f}, policy forward {per_round['policy'][-1] * 1e3:.1f} ms per "
              "simulated second", flush=True)
    slots = 1.0 / (cfg.time.long_slot_s or 0.1) * cfg.time.short_slots
    env = {"agents": agents, "short_slots_per_sim_s": slots}
    for key, values in per_round.items():
        env[f"{key}_ms_per_sim_s"] = statistics.median(values) * 1e3
    env["cosim_steps_per_s"] = slots / (env["cosim_ms_per_sim_s"] / 1e3)
    env["train_env_steps_per_s"] = slots / (env["train_env_ms_per_sim_s"] / 1e3)
    env["train_with_policy_steps_per_s"] = slots / ((env["train_env_ms_per_sim_s"] + env["policy_ms_per_sim_s"]) / 1e3)
    env["ratio_train_env"] = bench.median_ratio(per_round["cosim"], per_round["train_env"])
    env["ratio_train_with_policy"] = statistics.median(
        c / (t + p) for c, t, p in zip(per_round["cosim"], per_round["train_env"], per_round["policy"]))
    result["env"] = env
    print(f"environment ({agents} agents): CoSimulation {env['cosim_steps_per_s']:.0f} steps/s, training path "
          f"{env['train_env_steps_per_s']:.0f} steps/s = × {env['ratio_train_env']:.2f} (goal ≥ 0.8); with the "
          f"policy forward {env['train_with_policy_steps_per_s']:.0f} steps/s = × {env['ratio_train_with_policy']:.2f}")
    ns = [16, 100] if quick else [16, 100, 300]
    result["updates"] = bench_updates(ns, 0.2 if quick else 3.0, 1 if quick else args.rounds, equal_samples=not quick)
    result["memory"] = bench_memory()
    result["goals"] = {"ratio_train_env_min": 0.8, "update_ratio_at_100_min": 1.0}
    bench.write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
