"""``isac-cosim evaluate``, ``sweep`` and ``figures`` (registered into the main CLI by ``isac_cosim.cli``)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from isac_cosim.errors import UserError


def add_commands(sub, parser_class) -> None:
    """Register ``evaluate``, ``sweep`` and ``figures`` on the top-level subparsers of ``isac-cosim``."""
    p = sub.add_parser("evaluate", help="compare policies on the same seeds with 95 %% confidence intervals",
                       description="Run every policy on seeds 0…N−1 (one process per run, in parallel) and write "
                       "results.csv, results.json and results.png to --out. Exit code 0 when every run finished, 1 "
                       "when some failed (recorded in results.json and results.md; the others finish), 2 for bad "
                       "input.")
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
    p.add_argument("--resume", action="store_true", help="reuse the runs in --out that finished with the same "
                   "settings (continue an interrupted or partly failed evaluation, or add a policy and pair it with "
                   "the earlier runs)")
    p.set_defaults(handler=_cmd_evaluate)

    sw = sub.add_parser("sweep", help="run a grid of runs declared in a sweep file (resumable; local or Ray)",
                        description="Validate SWEEP.yaml (axes against the config schema, files, policies, scenario), "
                        "then run every point in its own process and write OUT/results.parquet and results.csv "
                        "(one row per point: axis values, policy, seed, metrics, run directory). Exit code 0 when "
                        "every point succeeded, 1 when some failed (their errors are in the tables), 2 for bad input.")
    sw.add_argument("file", metavar="SWEEP.yaml", help="the sweep file (format: isac_cosim/experiments/sweep.py)")
    sw.add_argument("--backend", default="local", help="local (child processes, default) or ray (Ray tasks; "
                    "needs the 'distributed' extra)")
    sw.add_argument("--workers", type=_positive_int, help="points run at once (default: the number of cores; with "
                    "Ray: the CPUs of the local Ray instance it starts)")
    sw.add_argument("--out", help="output folder (default: runs/sweeps/<sweep name>)")
    sw.add_argument("--resume", action="store_true", help="continue a sweep in --out: skip finished points, rerun "
                    "failed and unfinished ones")
    sw.add_argument("--ray-address", help="an existing Ray cluster (as for ray.init(address=...); default: "
                    "$RAY_ADDRESS, else a local instance)")
    sw.set_defaults(handler=_cmd_sweep)

    fg = sub.add_parser("figures", help="draw the figures of sweep results or of a training run (PNG and PDF)",
                        description="For a sweep folder (or its results.parquet / results.csv): every plotted metric "
                        "against every axis, mean and 95 %% CI over seeds, one line per policy. For a training run "
                        "folder (learning curves in *.csv): convergence of TTC, CRB, CR, KL, spacing and velocity "
                        "error and acceleration over training steps.")
    fg.add_argument("results", nargs="+", metavar="RESULTS", help="sweep folder, results file or training folder")
    fg.add_argument("--out", help="folder for the figures (default: RESULTS/figures)")
    fg.set_defaults(handler=_cmd_figures)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    """Validate the policies and the scenario, run the evaluation with a progress bar (a line per failed run), print
    its tables; exit code 0 when every run finished, 1 when some failed, 130 when interrupted."""
    from rich.console import Console
    from rich.progress import Progress

    from agents.policy import make_policy
    from isac_cosim import runner
    from isac_cosim.config import load_config
    from isac_cosim.experiments.evaluate import evaluate
    from isac_cosim.signals import SigtermAsInterrupt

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
    with Progress(console=console) as prog:
        task = prog.add_task("runs", total=total)

        def on_start(to_run: int, reused: int) -> None:
            if reused:
                prog.console.print(f"resume: {reused} finished runs reused, {to_run} to run")
            prog.advance(task, reused)

        def on_point(point: dict, result: dict) -> None:
            prog.advance(task)
            if result.get("status") != "ok":
                prog.console.print(f"[red]failed[/] {point['run_dir']}: {result.get('error')}")

        try:
            with SigtermAsInterrupt():
                result = evaluate(args.scenario, policies, seeds, config, Path(args.out), route_files=routes,
                                  duration_s=args.duration, jobs=args.jobs, record=args.record, resume=args.resume,
                                  on_start=on_start, on_point=on_point)
        except KeyboardInterrupt:
            console.print(f"interrupted: finished runs are in {args.out}; continue with --resume")
            return 130
    print_evaluation(result)
    failed = result["failed"]
    console.print(f"{total - len(failed)} ok, {len(failed)} failed" + (" (not in the statistics; listed in "
                  "results.md and results.json)" if failed else "") + f"; results: {Path(args.out) / 'results.csv'}, "
                  f"results.json, results.md, results.png, results_paired.png")
    return 1 if failed else 0


def print_evaluation(result: dict) -> None:
    """The per-policy table and the paired differences of an :func:`~isac_cosim.experiments.evaluate.evaluate`
    result on stdout (mean ± 95 % CI of every metric in ``METRICS``)."""
    from rich.console import Console
    from rich.table import Table

    from isac_cosim.experiments.evaluate import METRICS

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


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _cmd_sweep(args: argparse.Namespace) -> int:
    from rich.console import Console

    from isac_cosim.experiments.backends import check_backend
    from isac_cosim.experiments.sweep import load_sweep, read_sweep_file

    check_backend(args.backend)
    data = read_sweep_file(args.file)
    name = str(data.get("name") or Path(args.file).stem)
    out = Path(args.out) if args.out else Path("runs") / "sweeps" / name
    if (out / "sweep.json").exists() and not args.resume:
        raise UserError(f"--out {out}: holds a sweep already (sweep.json): pass --resume to continue it, or choose "
                        f"another --out")
    sweep = load_sweep(args.file, data, out)
    console = Console(stderr=True, soft_wrap=True)
    try:
        outcome = run_sweep_with_progress(sweep, out, console, backend=args.backend, workers=args.workers,
                                          resume=args.resume, ray_address=args.ray_address)
    except KeyboardInterrupt:
        console.print(f"interrupted: finished points are in {out}; continue with --resume")
        return 130
    for m in outcome.missing_metrics:
        console.print(f"[yellow]warning:[/] metric {m!r} is not in the runs' metrics.json (its column is empty)")
    console.print(f"{outcome.ok} ok, {outcome.failed} failed, {outcome.skipped} skipped (finished before) in "
                  f"{outcome.wall_s:.1f} s; results: {out / 'results.parquet'}, {out / 'results.csv'}")
    return 1 if outcome.failed else 0


def run_sweep_with_progress(sweep, out: Path, console, **kwargs):
    """:func:`~isac_cosim.experiments.executor.run_sweep` with a header, a progress bar over points and a line per
    failed point on ``console`` (a rich Console); SIGTERM interrupts it like Ctrl-C. Returns the SweepOutcome."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskID,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from isac_cosim.experiments.executor import run_sweep

    for note in sweep.notes:
        console.print(f"[yellow]note:[/] {note}")
    n_axes = sum(len(s.axes) for s in sweep.studies)
    console.print(f"[bold]isac-cosim sweep[/] {sweep.name}: {len(sweep.studies)} studies, {n_axes} axes, "
                  f"{len(sweep.policies)} policies × {len(sweep.seeds)} seeds = {len(sweep.points)} points, "
                  f"backend {kwargs.get('backend', 'local')}, out {out}")
    progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                        TimeRemainingColumn(), console=console)
    state = {"ok": 0, "failed": 0}
    bar: TaskID | None = None

    def on_start(to_run: int, skipped: int) -> None:
        nonlocal bar
        if skipped:
            console.print(f"resume: {skipped} finished points skipped, {to_run} to run")
        bar = progress.add_task("points", total=to_run)

    def on_point(task: dict, result: dict) -> None:
        state["ok" if result.get("status") == "ok" else "failed"] += 1
        if bar is None:
            raise RuntimeError("a point finished before the sweep started (on_start was not called)")
        progress.update(bar, advance=1, description=f"points (ok {state['ok']}, failed {state['failed']})")
        if result.get("status") != "ok":
            progress.console.print(f"[red]failed[/] {task['run_dir']}: {result.get('error')}")

    from isac_cosim.signals import SigtermAsInterrupt

    with SigtermAsInterrupt(), progress:
        return run_sweep(sweep, out, on_start=on_start, on_point=on_point, **kwargs)


def _cmd_figures(args: argparse.Namespace) -> int:
    from isac_cosim.experiments.figures import draw

    for path in args.results:
        out = Path(args.out) if args.out else Path(path if Path(path).is_dir() else Path(path).parent) / "figures"
        files = draw(path, out)
        for f in files:
            print(f)
    return 0


def _cell(s: dict) -> str:
    mean, ci = s["mean"], s["ci95"]
    if not math.isfinite(mean):
        return "–"
    fmt = "{:.3g}"
    return fmt.format(mean) + ("" if not math.isfinite(ci) else " ± " + fmt.format(ci))
