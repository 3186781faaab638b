"""Benchmark the RL environments against the co-simulation they wrap, in the same run.

At paper scale (urban_4lane high density, ~300 vehicles, ~200 CAV slots + 4 RSUs, K = 64, T = 10) it times one
simulated second of:

* ``CoSimulation.step`` with the ``random`` baseline (10 long-term slots): like the environment, it decides its
  requests anew in every short-term slot (``nearest`` reuses them within a long-term slot);
* the raw PettingZoo ``ParallelEnv.step`` (100 short-term steps), actions prepared outside the timing;
* the TorchRL training path, ``IsacTorchEnv`` (100 ``step`` + ``step_mdp`` calls).

Same workload. The environment's overhead is what is measured, so the env rides on the base policy ``random``
(``agents.base_policy``: its requests and radio plans) with zero CAV residuals (``EnvCore.heuristic_cav_action``)
and random RSU residuals, prepared outside the timing as an agent's forward pass would be. All three paths are
timed over the same simulated windows. For reference it also times the PettingZoo env with fully
random actions (random accelerations change the traffic itself, so SUMO and the VoI windows cost more).

Goals (issue 6): raw env ≤ 1.3× and TorchRL ≤ 2× the co-simulation, per simulated second. Medians of
``--repeats`` windows of ``--seconds`` simulated seconds each.

    python scripts/bench_env.py [--quick] [--json OUT]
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

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "sumo_scenarios" / "urban_4lane"


def config(warmup_s: float, duration_s: float):
    from isac_cosim.config import load_config

    return load_config(SCEN / "paper.yaml", [f"time.warmup_s={warmup_s}", f"time.duration_s={duration_s}",
                                             "agents.base_policy=random"])


def _actions(env, rng: np.random.Generator, heuristic: bool) -> dict[str, np.ndarray]:
    """Per-agent actions: uniform random, or the base's (zero CAV residuals) with uniform random RSU residuals."""
    if not heuristic:
        return {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
    core = env.core
    cav = core.heuristic_cav_action()
    rsu = rng.uniform(-1, 1, (core.layout.n_rsu, core.layout.rsu_act_dim)).astype(np.float32)
    idx = env._index
    return {a: (cav[idx[a]] if a[0] == "c" else rsu[idx[a]]) for a in env.agents}


def time_pettingzoo(cfg, seconds: float, repeats: int, heuristic: bool = True) -> tuple[list[float], int]:
    from agents.policy import make_base_policy
    from isac_cosim.env.pettingzoo import IsacParallelEnv

    env = IsacParallelEnv(SCEN / "urban_4lane.sumocfg", cfg, base_policy=make_base_policy(cfg))
    env.reset(seed=cfg.seed)
    rng = np.random.default_rng(0)
    steps = int(round(seconds / env.core.sim.short_slot_s))
    out = []
    for k in range(repeats + 1):
        spent = 0.0
        for _ in range(steps):
            actions = _actions(env, rng, heuristic)
            t0 = time.perf_counter()
            env.step(actions)
            spent += time.perf_counter() - t0
        if k:
            out.append(spent / seconds)
    n_agents = len(env.possible_agents)
    env.close()
    return out, n_agents


def time_torchrl(cfg, seconds: float, repeats: int) -> list[float]:
    import torch
    from torchrl.envs.utils import step_mdp

    from agents.policy import make_base_policy
    from isac_cosim.env.torchrl import IsacTorchEnv

    env = IsacTorchEnv(SCEN / "urban_4lane.sumocfg", cfg, base_policy=make_base_policy(cfg))
    env.set_seed(cfg.seed)
    td = env.reset()
    steps = int(round(seconds / env.core.sim.short_slot_s))
    out = []
    for k in range(repeats + 1):
        spent = 0.0
        for _ in range(steps):
            td = env.rand_action(td)
            cav = env.core.heuristic_cav_action()
            td["cav", "action"][:, :2] = torch.from_numpy(cav[:, :2])
            t0 = time.perf_counter()
            td = step_mdp(env.step(td))
            spent += time.perf_counter() - t0
        if k:
            out.append(spent / seconds)
    env.close()
    torch.set_num_threads(1)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = bench.parser(__doc__, "short warm-up and windows (CI smoke)")
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per window (default 5)")
    bench.add_repeats(ap, "windows per path; the median is reported (default 3)")
    ap.add_argument("--rounds", type=int, default=3,
                    help="rounds of all paths in turn (fresh SUMO each); ratios are per round, then the median "
                         "(robust to this VM's drift; default 3)")
    bench.add_json(ap)
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    seconds, repeats, warm, rounds = (0.5, 1, 20.0, 1) if args.quick else (args.seconds, args.repeats, 120.0,
                                                                           args.rounds)
    cfg = config(warm, seconds * (repeats + 2) + 1.0)
    paths = ("cosim", "pettingzoo", "torchrl", "pettingzoo_random_actions")
    per_round: dict[str, list[float]] = {p: [] for p in paths}
    n_agents = 0
    for k in range(rounds):
        per_round["cosim"].append(statistics.median(bench.cosim_window_s(SCEN / "urban_4lane.sumocfg", cfg, seconds,
                                                                          repeats)))
        pz, n_agents = time_pettingzoo(cfg, seconds, repeats)
        per_round["pettingzoo"].append(statistics.median(pz))
        per_round["torchrl"].append(statistics.median(time_torchrl(cfg, seconds, repeats)))
        per_round["pettingzoo_random_actions"].append(
            statistics.median(time_pettingzoo(cfg, seconds, repeats, heuristic=False)[0]))
        print(f"round {k + 1}/{rounds}: " + ", ".join(f"{p} {per_round[p][-1] * 1e3:.1f}" for p in paths)
              + " ms per simulated second", flush=True)
    result: dict = {"agents": n_agents, "rounds": rounds, "windows_per_round": repeats, "window_sim_s": seconds}
    for p in paths:
        result[f"{p}_ms_per_sim_s"] = statistics.median(per_round[p]) * 1e3
        result[f"{p}_ms_per_sim_s_rounds"] = [v * 1e3 for v in per_round[p]]
    for p in paths[1:]:
        name = p.replace("_actions", "") + "_ratio" if p != "pettingzoo_random_actions" else "pettingzoo_random_ratio"
        result[name] = bench.median_ratio(per_round[p], per_round["cosim"])
    result["goals"] = {"pettingzoo_ratio_max": 1.3, "torchrl_ratio_max": 2.0}
    print(f"agents (CAV slots + RSUs): {n_agents}; wall ms per simulated second (median over {rounds} rounds of the "
          f"median of {repeats} windows); ratio = median of the per-round ratios")
    print(f"  CoSimulation.step        {result['cosim_ms_per_sim_s']:8.1f}")
    print(f"  PettingZoo step          {result['pettingzoo_ms_per_sim_s']:8.1f}   × {result['pettingzoo_ratio']:.2f}"
          "  (goal ≤ 1.3)")
    print(f"  TorchRL step             {result['torchrl_ms_per_sim_s']:8.1f}   × {result['torchrl_ratio']:.2f}"
          "  (goal ≤ 2)")
    print(f"  PettingZoo, random (u,α) {result['pettingzoo_random_actions_ms_per_sim_s']:8.1f}   × "
          f"{result['pettingzoo_random_ratio']:.2f}  (different traffic; reference only)")
    bench.write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
