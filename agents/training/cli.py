"""``isac-cosim train`` (registered into the main CLI by ``isac_cosim.cli``, which imports this lazily)."""

from __future__ import annotations

import argparse
import math
import sys


def _steps(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer number of environment steps, got {text!r}") \
            from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer number of environment steps, got {text!r}")
    return value


def add_commands(sub, parser_class) -> None:
    """Register ``train`` (two-time-scale MADDPG, paper Algorithm 1) on the top-level subparsers of
    ``isac-cosim``."""
    p = sub.add_parser("train", help="train the two-time-scale MADDPG agents (CAVs and RSUs) on a scenario",
                       description="Train the CAV and RSU agents with two-time-scale MADDPG (paper Algorithm 1). "
                       "Writes OUT/config.yaml, manifest.json, curves.csv, episodes.csv, train.mcap (/train/* "
                       "channels), checkpoints/ and policy.pt (evaluate it with --policies ...,ckpt:OUT/policy.pt).",
                       epilog="example:\n  isac-cosim train --scenario sumo_scenarios/tiny/tiny.sumocfg --steps 3000 "
                       "--out runs/train-tiny\n  isac-cosim train --scenario sumo_scenarios/tiny/tiny.sumocfg --steps "
                       "6000 --out runs/train-tiny --resume",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", required=True, help="a SUMO .sumocfg")
    p.add_argument("--config", help="YAML configuration (sections agents and train hold the learning settings)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key "
                   "(repeatable), e.g. --set train.workers=4")
    p.add_argument("--route-files", help="comma-separated demand files replacing the .sumocfg's")
    p.add_argument("--steps", type=_steps, required=True, help="train until this many environment steps (short-term "
                   "slots, summed over workers; with --resume: the new total)")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--warm-start", metavar="STATE", help="start a new run from a training state (a state.pt or a "
                   "folder holding one, e.g. a committed one): networks, optimisers, normalisers and counters, with "
                   "empty replay buffers; the configuration may differ only in train.*")
    p.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="where the networks learn (default cpu)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_train)


def _fmt(value: object, spec: str) -> str:
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return "–"
    return format(value, spec)


def _cmd_train(args: argparse.Namespace) -> int:
    import torch
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from agents.training.trainer import Trainer, resolve
    from isac_cosim.threads import pin_threads

    pin_threads()
    torch.set_num_threads(1)
    routes = [p for p in args.route_files.split(",") if p] if args.route_files else None
    setup = resolve(args.scenario, args.config, args.set, routes, args.out, args.steps, args.resume, args.device,
                    sys.argv, args.warm_start)
    trainer = Trainer(setup)
    console = Console(stderr=True, soft_wrap=True)
    try:
        trainer.open()
        if trainer.frames >= setup.steps:
            console.print(f"{setup.out_dir}: already at step {trainer.frames} ≥ --steps {setup.steps}; nothing to do")
            return 0
        lay = trainer.env_layout
        console.print(f"[bold]isac-cosim train[/] {setup.scenario}: {lay.n_cav} CAV slots, {lay.n_rsu} RSUs, "
                      f"{trainer.n_workers} worker(s), device {setup.device}, out {setup.out_dir}"
                      + (f" (resumed at step {trainer.frames})" if setup.resume else "")
                      + (f" (warm start at step {trainer.frames})" if setup.warm_start else ""))
        columns = [TextColumn("train"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("reward {task.fields[reward]}  TTC {task.fields[ttc]} s  CR {task.fields[cr]}  "
                              "ep {task.fields[episode]}"), TimeElapsedColumn()]
        with Progress(*columns, console=console, disable=args.quiet, refresh_per_second=4) as prog:
            task = prog.add_task("train", total=setup.steps, completed=trainer.frames, reward="–", ttc="–", cr="–",
                                 episode=trainer.episode)

            def advance(status: dict) -> None:
                prog.update(task, completed=status["step"], reward=_fmt(status["cav_reward"], ".3f"),
                            ttc=_fmt(status["ttc_mean_s"], ".2f"), cr=_fmt(status["cr_ratio"], ".3f"),
                            episode=status["episode"])

            row = trainer.run(advance)
    finally:
        trainer.close()
    stopped = row.get("stopped_by")
    console.print(f"{'stopped by ' + stopped + ' at' if stopped else 'done:'} step {trainer.frames}, "
                  f"{trainer.episode} episodes; checkpoint {setup.out_dir / 'checkpoints'}, policy "
                  f"{setup.out_dir / 'policy.pt'}, curves {setup.out_dir / 'curves.csv'}")
    return 130 if stopped else 0
