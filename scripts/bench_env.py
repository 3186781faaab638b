"""Benchmark the RL environments against the co-simulation they wrap, in the same run.

At paper scale (urban_4lane high density, ~300 vehicles, ~200 CAV slots + 4 RSUs, K = 64, T = 10) it times one
simulated second of:

* ``CoSimulation.step`` with the ``random`` baseline (10 long-term slots): like the environment, it decides its
  requests anew in every short-term slot (``nearest`` reuses them within a long-term slot);
* the raw PettingZoo ``ParallelEnv.step`` (100 short-term steps), actions prepared outside the timing;
* the TorchRL training path, ``IsacTorchEnv`` (100 ``step`` + ``step_mdp`` calls with spec-sampled actions).

The env's actions request ~half of the candidates, so its radio load is budget-limited like the heuristic's.
Goals (issue 6): raw env ≤ 1.3× and TorchRL ≤ 2× the co-simulation, per simulated second. Medians of
``--repeats`` windows of ``--seconds`` simulated seconds each.

    python scripts/bench_env.py [--quick] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "sumo_scenarios" / "urban_4lane"


def config(warmup_s: float, duration_s: float):
    from isac_cosim.config import load_config

    return load_config(SCEN / "paper.yaml", [f"time.warmup_s={warmup_s}", f"time.duration_s={duration_s}"])


def time_cosim(cfg, seconds: float, repeats: int) -> list[float]:
    from agents.policy import make_policy
    from isac_cosim import runner
    from isac_cosim.cosim import CoSimulation

    run = runner.prepare(SCEN / "urban_4lane.sumocfg", cfg, policy="random")
    backend = runner.make_backend(run)
    sim = CoSimulation(backend, run.rsus, cfg, make_policy("random", cfg))
    sim.start()
    sim.run(1.0)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.run(sim.sim_seconds + seconds)
        out.append((time.perf_counter() - t0) / seconds)
    backend.close()
    return out


def time_pettingzoo(cfg, seconds: float, repeats: int) -> tuple[list[float], int]:
    from isac_cosim.env.pettingzoo import IsacParallelEnv

    env = IsacParallelEnv(SCEN / "urban_4lane.sumocfg", cfg)
    env.reset(seed=cfg.seed)
    rng = np.random.default_rng(0)
    steps = int(round(seconds / env.core.sim.short_slot_s))
    out = []
    for k in range(repeats + 1):
        spent = 0.0
        for _ in range(steps):
            actions = {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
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

    from isac_cosim.env.torchrl import IsacTorchEnv

    env = IsacTorchEnv(SCEN / "urban_4lane.sumocfg", cfg)
    env.set_seed(cfg.seed)
    td = env.reset()
    steps = int(round(seconds / env.core.sim.short_slot_s))
    out = []
    for k in range(repeats + 1):
        t0 = time.perf_counter()
        for _ in range(steps):
            td = env.rand_action(td)
            td = step_mdp(env.step(td))
        if k:
            out.append((time.perf_counter() - t0) / seconds)
    env.close()
    torch.set_num_threads(1)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short warm-up and windows (CI smoke)")
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per window (default 5)")
    ap.add_argument("--repeats", type=int, default=3, help="windows per path; the median is reported (default 3)")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    seconds, repeats, warm = (0.5, 1, 20.0) if args.quick else (args.seconds, args.repeats, 120.0)
    cfg = config(warm, seconds * (repeats + 2) + 1.0)
    cosim = statistics.median(time_cosim(cfg, seconds, repeats))
    pz, n_agents = time_pettingzoo(cfg, seconds, repeats)
    trl = time_torchrl(cfg, seconds, repeats)
    result = {"agents": n_agents, "cosim_ms_per_sim_s": cosim * 1e3, "pettingzoo_ms_per_sim_s": statistics.median(pz) * 1e3,
              "torchrl_ms_per_sim_s": statistics.median(trl) * 1e3}
    result["pettingzoo_ratio"] = result["pettingzoo_ms_per_sim_s"] / result["cosim_ms_per_sim_s"]
    result["torchrl_ratio"] = result["torchrl_ms_per_sim_s"] / result["cosim_ms_per_sim_s"]
    result["goals"] = {"pettingzoo_ratio_max": 1.3, "torchrl_ratio_max": 2.0}
    print(f"agents (CAV slots + RSUs): {n_agents}; wall ms per simulated second, median of {repeats}")
    print(f"  CoSimulation.step       {result['cosim_ms_per_sim_s']:8.1f}")
    print(f"  PettingZoo step         {result['pettingzoo_ms_per_sim_s']:8.1f}   × {result['pettingzoo_ratio']:.2f}"
          "  (goal ≤ 1.3)")
    print(f"  TorchRL step            {result['torchrl_ms_per_sim_s']:8.1f}   × {result['torchrl_ratio']:.2f}"
          "  (goal ≤ 2)")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
