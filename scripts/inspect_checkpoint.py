"""What a trained checkpoint's actors output on real observations (saturation, state dependence).

Runs the environment on a scenario with its base controller (zero residuals) for a short while, takes the
observations of the live CAVs and RSUs, applies each checkpoint's actors (deterministic, as ``evaluate`` does) and
prints per action head the mean, the standard deviation across agents and the share of agents with |a| > 0.9. A
head whose share is 1 is saturated; a head whose standard deviation is ~0 ignores the state.

    python scripts/inspect_checkpoint.py CKPT.pt [CKPT.pt ...] [--scenario X.sumocfg] [--config Y.yaml]
                                         [--seed N] [--slots N]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from isac_cosim.threads import pin_threads

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "sumo_scenarios" / "urban_4lane"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", metavar="CKPT.pt")
    ap.add_argument("--scenario", default=str(SCEN / "urban_4lane.sumocfg"))
    ap.add_argument("--config", default=str(SCEN / "paper.yaml"),
                    help="YAML configuration (default: urban_4lane's paper.yaml; \"\" for the defaults)")
    ap.add_argument("--seed", type=int, default=7, help="episode seed (default 7: not an evaluation seed)")
    ap.add_argument("--slots", type=int, default=20, help="short-term slots driven by the controller first")
    args = ap.parse_args(argv)
    pin_threads()
    import numpy as np
    import torch

    from agents.checkpoint import load_checkpoint
    from isac_cosim.config import load_config
    from isac_cosim.env.core import EnvCore
    from isac_cosim.errors import UserError

    torch.set_num_threads(1)
    try:
        checkpoints = [load_checkpoint(p) for p in args.checkpoints]
        env = EnvCore(args.scenario, load_config(args.config or None, ["time.duration_s=5"]))
        for ck in checkpoints:
            ck.check_layout(env.layout)
    except UserError as exc:
        print(f"inspect_checkpoint: error: {exc}", file=sys.stderr)
        return 2
    env.reset(seed=args.seed)
    for _ in range(args.slots):
        env.step(env.heuristic_cav_action(), np.zeros((env.layout.n_rsu, env.layout.rsu_act_dim), np.float32))
    cav_obs = env.cav_obs[env.cav_alive]
    print(f"{args.scenario}, seed {args.seed}, after {args.slots} slots: {len(cav_obs)} live CAVs, "
          f"{env.layout.n_rsu} RSUs")
    for path, ck in zip(args.checkpoints, checkpoints):
        a_cav, a_rsu = ck.act(cav_obs, env.rsu_obs)
        print(f"{path} (CAV action {ck.action['cav_action']} on base {ck.base_policy!r})")
        for group, a in (("cav", a_cav), ("rsu", a_rsu)):
            for j in range(a.shape[1]):
                print(f"  {group} a{j}: mean {a[:, j].mean():+.3f}  sd {a[:, j].std():.3f}  "
                      f"|a| > 0.9: {np.mean(np.abs(a[:, j]) > 0.9):.2f}")
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
