"""``isac-cosim evaluate`` (registered into the main CLI by ``isac_cosim.cli``)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from isac_cosim.errors import UserError


def add_commands(sub, parser_class) -> None:  # noqa: ANN001
    p = sub.add_parser("evaluate", help="compare policies on the same seeds with 95 %% confidence intervals",
                       description="Run every policy on seeds 0…N−1 (one process per run, in parallel) and write "
                       "results.csv, results.json and results.png to --out.")
    p.add_argument("--scenario", required=True, help="a SUMO .sumocfg")
    p.add_argument("--policies", required=True, help="comma-separated: none,nearest,voi,all,random,aoi,ttc,genie,"
                   "dou_lite,liu_lite or ckpt:PATH")
    p.add_argument("--seeds", type=int, default=5, help="number of seeds (0 … N−1; default 5)")
    p.add_argument("--seed-base", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--duration", type=float, help="simulated seconds per run after warm-up")
    p.add_argument("--config", help="YAML configuration shared by every run")
    p.add_argument("--route-files", help="comma-separated demand files replacing the .sumocfg's")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--jobs", type=int, help="parallel processes (default: the number of cores)")
    p.add_argument("--record", action="store_true", help="also write each run's MCAP log")
    p.set_defaults(handler=_cmd_evaluate)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from agents.policy import make_policy
    from isac_cosim import runner
    from isac_cosim.config import load_config
    from isac_cosim.experiments.evaluate import METRICS, evaluate

    if args.seeds < 1:
        raise UserError(f"--seeds: expected a positive integer, got {args.seeds}")
    if args.duration is not None and not args.duration > 0:
        raise UserError(f"--duration: expected a positive number of seconds, got {args.duration}")
    config = load_config(args.config, args.set)
    policies = [p for p in args.policies.split(",") if p]
    if not policies:
        raise UserError("--policies: expected a comma-separated list of policy names")
    for name in policies:
        make_policy(name, config)
    routes = [p for p in args.route_files.split(",") if p] if args.route_files else None
    runner.prepare(args.scenario, config, routes, policies[0], args.duration)
    seeds = list(range(args.seed_base, args.seed_base + args.seeds))
    console = Console(stderr=True, soft_wrap=True)
    total = len(policies) * len(seeds)
    console.print(f"[bold]isac-cosim evaluate[/] {args.scenario}: {len(policies)} policies × {len(seeds)} seeds "
                  f"= {total} runs, out {args.out}")
    from rich.progress import Progress

    with Progress(console=console) as prog:
        task = prog.add_task("runs", total=total)
        result = evaluate(args.scenario, policies, seeds, config, Path(args.out), route_files=routes,
                           duration_s=args.duration, jobs=args.jobs, record=args.record,
                           on_done=lambda job, m: prog.advance(task))
    summary, paired, reference = result["summary"], result["paired"], result["reference"]
    table = Table(title="policies (mean ± 95 % CI across seeds)")
    table.add_column("policy")
    for m in METRICS:
        table.add_column(m, justify="right")
    for policy, stats in summary.items():
        table.add_row(policy, *[_cell(stats[m]) for m in METRICS])
    out_console = Console()
    if not out_console.is_terminal:
        out_console = Console(width=220)
    out_console.print(table)
    if paired:
        diff = Table(title=f"paired difference to {reference} on the same seeds (mean ± 95 % CI)")
        diff.add_column("policy")
        for m in METRICS:
            diff.add_column(m, justify="right")
        for policy, stats in paired.items():
            diff.add_row(policy, *[_cell(stats[m]) for m in METRICS])
        out_console.print(diff)
    console.print(f"results: {Path(args.out) / 'results.csv'}, results.json, results.png, results_paired.png")
    return 0


def _cell(s: dict) -> str:
    mean, ci = s["mean"], s["ci95"]
    if not math.isfinite(mean):
        return "–"
    fmt = "{:.3g}"
    return fmt.format(mean) + ("" if not math.isfinite(ci) else " ± " + fmt.format(ci))
