"""The reproduction of the seed paper's results: ``isac-cosim reproduce`` (``scripts/reproduce_paper.py`` is a thin
wrapper with the same options and output).

For every sweep file of a paper figure (``fig*.yaml`` in ``--sweeps``, by default urban_4lane's; our own studies in
that folder, e.g. ``budget.yaml``, are left out) it runs the sweep on ``isac-cosim sweep``'s executor, draws its
figures and checks that every expected PNG and PDF file exists (a missing one: exit 1); with ``--training DIR`` it
also draws the convergence figures of that training run. The results page (``docs/results.md``; ``OUT/results.md``
with ``--quick``) holds the figures, the evaluations given with ``--evaluation`` and the claims table: each claim of
the paper beside the paired relative change of the proposed policy against each benchmark, with its 95 % CI.

* :data:`CLAIMS`: the claims registry; :func:`claims_table`: each claim beside what is measured;
* :func:`quick_variant`: the ``--quick`` sweeps (2 seeds, the first and last value of each axis, the proposed policy
  and the two benchmarks, 10 s warm-up and 4 s measured: a smoke test of the chain whose numbers mean nothing);
  :func:`shrink`: the sweeps with ``--seeds``, ``--duration``, ``--warmup`` and ``--policies`` (the page says so);
* :func:`write_page`: the results page; :func:`run`: the whole chain; :func:`add_arguments` and
  :func:`add_commands`: its command line.

Paths default to the repository this package runs from (:data:`REPO`: its sweep files, ``runs/``, ``docs/``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
"""The repository checkout the package runs from (the paper's sweep files, ``runs/``, ``docs/``)."""
SWEEPS = REPO / "sumo_scenarios" / "urban_4lane" / "sweeps"
PAPER_SWEEPS = "fig*.yaml"
"""The sweep files of the paper's figures in the sweeps folder (the others are studies of our own)."""
BENCHMARKS = ("dou_lite", "liu_lite")
"""The paper's Benchmark 1 (Dou et al.) and Benchmark 2 (Liu et al.), as reconstructed in MODEL 12."""
TTC, CRB_THETA, CRB_D, CR = "ttc_mean_s", "crb_theta_mean_rad2", "crb_d_mean_m2", "cr_ratio"


@dataclass(frozen=True)
class Claim:
    """One claim of the paper: ``paper`` maps each benchmark to the claimed relative change in % (+ = larger)."""

    where: str
    quantity: str
    sweep: str | None
    study: str | None
    metrics: tuple[str, ...]
    paper: dict[str, float]
    filter: dict | None = None
    up_to: bool = False
    note: str = ""


def _crb(where: str, sweep: str, study: str, paper: dict[str, float], **kw) -> Claim:
    """A CRB claim: read on both CRBs (θ and d)."""
    return Claim(where, "CRB", sweep, study, (CRB_THETA, CRB_D), paper, **kw)


CLAIMS = (
    Claim("Abstract", "CR ratio: at least 33 % lower", None, None, (CR,), {"dou_lite": -33, "liu_lite": -33},
          note="pooled over every point of every sweep"),
    Claim("Abstract, VII", "TTC: up to 66 % higher", None, None, (TTC,), {"dou_lite": 66, "liu_lite": 66}, up_to=True,
          note="pooled over every point of every sweep"),
    Claim("Fig. 1 (a)", "TTC at convergence", "fig3", "antennas", (TTC,), {"dou_lite": 33, "liu_lite": 66},
          filter={"radio.n_antennas": 32}, note="at the Table I configuration of the sweep, not a training curve"),
    _crb("Fig. 1 (b)", "fig3", "antennas", {"dou_lite": -32, "liu_lite": -75}, filter={"radio.n_antennas": 32},
         note="at the Table I configuration of the sweep, not a training curve"),
    Claim("Fig. 2 (a)", "TTC vs number of CAVs", "fig2", "cavs", (TTC,), {"dou_lite": 22, "liu_lite": 43}),
    _crb("Fig. 2 (b)", "fig2", "cavs", {"dou_lite": -6, "liu_lite": -8}),
    Claim("Fig. 2 (c)", "TTC vs number of HDVs", "fig2", "hdvs", (TTC,), {"dou_lite": 33, "liu_lite": 53}),
    _crb("Fig. 2 (d)", "fig2", "hdvs", {"dou_lite": -72, "liu_lite": -83}),
    Claim("Fig. 2 (e)", "TTC vs number of RSUs", "fig2", "rsus", (TTC,), {"dou_lite": 24, "liu_lite": 43}),
    _crb("Fig. 2 (f)", "fig2", "rsus", {"dou_lite": -7, "liu_lite": -8}),
    Claim("Fig. 3 (a)", "TTC vs antennas", "fig3", "antennas", (TTC,), {"dou_lite": 26, "liu_lite": 42}),
    _crb("Fig. 3 (b)", "fig3", "antennas", {"dou_lite": -6, "liu_lite": -7}),
    Claim("Fig. 3 (c)", "TTC vs transmit power: up to", "fig3", "power", (TTC,), {"dou_lite": 54, "liu_lite": 80},
          up_to=True),
    _crb("Fig. 3 (d)", "fig3", "power", {"dou_lite": -7, "liu_lite": -8}),
)
"""The claims registry: each quantitative claim of the paper with the sweep and study that measure it (``sweep``
None: pooled over every point of every sweep) and, with ``filter``, the axis values it is read at."""
QUALITATIVE = (
    "Fig. 1 (c): the proposed model ends with no collision risk; Fig. 3 (e): the KL divergence starts near 0.9 and "
    "decreases; Fig. 3 (f), Fig. 4: smaller spacing and velocity errors and a smoother input acceleration than the "
    "benchmarks. These need a training run (`--training DIR`); their figures are below when one is given."
)


def quick_variant(data: dict, proposed: str) -> dict:
    """The sweep with tiny budgets: 2 seeds, the first and last value of every axis, the proposed policy and the
    benchmarks, 10 s warm-up and 4 s measured."""
    d = json.loads(json.dumps(data))
    d["seeds"] = 2
    d["policies"] = [proposed, *BENCHMARKS]
    d["set"] = {**(d.get("set") or {}), "time.warmup_s": 10, "time.duration_s": 4}
    studies = d.get("studies") or {"main": {"axes": d.get("axes")}}
    for study in studies.values():
        for name, axis in study["axes"].items():
            values = axis["values"] if isinstance(axis, dict) else axis
            trimmed = values[:1] + values[-1:] if len(values) > 1 else values
            if isinstance(axis, dict):
                axis["values"] = trimmed
            else:
                study["axes"][name] = trimmed
    return d


def _policy_name(entry) -> str:
    return entry["name"] if isinstance(entry, dict) else str(entry)


def shrink(data: dict, seeds: int | None, duration: float | None, warmup: float | None,
           policies: list[str] | None = None) -> dict:
    """The sweep with ``policies`` only (a subset of its own), ``seeds`` seeds, ``duration`` seconds measured and
    ``warmup`` seconds of warm-up, each where given; the sweep file's ``data`` is not modified."""
    d = json.loads(json.dumps(data))
    if policies:
        d["policies"] = [p for p in d.get("policies", []) if _policy_name(p) in policies]
    if seeds:
        d["seeds"] = seeds
    extra = {}
    if duration:
        extra["time.duration_s"] = duration
    if warmup is not None:
        extra["time.warmup_s"] = warmup
    if extra:
        d["set"] = {**(d.get("set") or {}), **extra}
    return d


def _pct(x: float) -> str:
    return "–" if not math.isfinite(x) else f"{100 * x:+.1f} %"


def claims_table(results: dict[str, tuple[list[dict], dict]], proposed: str) -> list[str]:
    """Markdown rows of the claims table."""
    from isac_cosim.experiments.compare import relative_change, verdict
    from isac_cosim.experiments.labels import metric_label

    lines = ["| where | claim | metric | vs | paper | ours: mean over the points [95 % CI] | ours: range over "
             "the axis | pairs | sign as claimed? |", "|---|---|---|---|---|---|---|---|---|"]
    for c in CLAIMS:
        if c.sweep is None:
            rows = [{**r, "sweep": name} for name, (rs, _) in results.items() for r in rs]
            cells = ["sweep", "study"] + sorted({a["name"] for _, m in results.values() for s in m["studies"]
                                                 for a in s["axes"]})
        elif c.sweep in results:
            rows_all, meta = results[c.sweep]
            rows = [r for r in rows_all if r.get("study") == c.study]
            cells = [a["name"] for s in meta["studies"] if s["name"] == c.study for a in s["axes"]]
        else:
            continue
        for metric in c.metrics:
            for bench, paper in c.paper.items():
                ch = relative_change(rows, proposed, bench, metric, cells, where=c.filter)
                ci = "" if not math.isfinite(ch.ci_low) else f" [{_pct(ch.ci_low)}, {_pct(ch.ci_high)}]"
                if ch.n and not math.isfinite(ch.mean):
                    ci = " (the benchmark's mean is 0)"
                rng = "–" if not ch.cells else f"{_pct(ch.cell_min)} … {_pct(ch.cell_max)}"
                claim = c.quantity + (f" ({c.note})" if c.note else "")
                lines.append(f"| {c.where} | {claim} | {metric_label(metric)} | {bench} | "
                             f"{'up to ' if c.up_to else ''}{paper:+.0f} % | {_pct(ch.mean)}{ci} | {rng} | {ch.n} | "
                             f"{verdict(ch, 1 if paper > 0 else -1)} |")
    return lines


def git_commit(repo: Path = REPO) -> str:
    """The short hash of ``repo``'s checked-out commit ("unknown" outside a git checkout): a page's provenance."""
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=repo,
                              check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _settings(sweep) -> str:
    cfg = sweep.points[0].config if sweep.points else {}
    t = cfg.get("time", {})
    return (f"{len(sweep.points)} points: {len(sweep.policies)} policies × {len(sweep.seeds)} seeds over "
            f"{sum(len(s.axes) for s in sweep.studies)} axes; warm-up {t.get('warmup_s')} s, measured "
            f"{t.get('duration_s')} s per point")


def evaluation_section(ev_dir: Path, fig_dir: Path, rel: str) -> list[str]:
    """The tables of an ``isac-cosim evaluate`` folder (its ``results.md``) and its paired-difference figure."""
    ev_dir = Path(ev_dir)
    table = (ev_dir / "results.md").read_text()
    manifests = sorted(ev_dir.glob("runs/*/manifest.json"))
    about = ""
    if manifests:
        man = json.loads(manifests[0].read_text())
        demand = [Path(f).name for f in man.get("inputs", {}) if ".rou." in Path(f).name]
        about = (f" Scenario `{os.path.relpath(man.get('scenario', '?'), REPO)}` (demand {', '.join(demand) or '?'}), "
                 f"{man.get('duration_s')} s measured after the warm-up per run.")
    lines = [f"### Evaluation `{ev_dir.name}`", "",
             f"`isac-cosim evaluate` output in `{ev_dir}`.{about} Mean ± 95 % CI across seeds, then the paired "
             "differences to the reference on the same seeds.", "", table.strip(), ""]
    png = ev_dir / "results_paired.png"
    if png.is_file():
        fig_dir.mkdir(parents=True, exist_ok=True)
        target = fig_dir / f"eval_{ev_dir.name}_paired.png"
        shutil.copyfile(png, target)
        lines += [f"![{target.stem}]({rel}/{target.name})", ""]
    return lines


BUDGET_TABLE = REPO / "docs" / "eval" / "budget" / "table.md"
BUDGET_FIGURE = REPO / "docs" / "figures" / "results" / "budget_tradeoff.png"


def budget_section(page: Path) -> list[str]:
    """The equal-budget study's section of the page (our study, not the paper's: ``scripts/budget_study.py`` writes
    its table and figure); empty when the study has not been run."""
    if not BUDGET_TABLE.exists():
        return []
    body = [ln for ln in BUDGET_TABLE.read_text().splitlines() if not ln.startswith("<!--")]
    lines = ["## Request orderings at equal request budgets (issue 19; not a figure of the paper)", "",
             "`python scripts/budget_study.py` (the sweeps `sumo_scenarios/urban_4lane/sweeps/budget.yaml`, "
             "`budget_refs.yaml` and `budget_floor.yaml`, then this table and figure). `control.request_budget` caps "
             "the items each ordering asks for per CAV and short-term slot (auto: what the RUs carry). What it shows: "
             "README, \"Request orderings at equal request budgets\".", ""]
    if BUDGET_FIGURE.exists():
        lines += [f"![budget_tradeoff]({os.path.relpath(BUDGET_FIGURE, page.parent)})", ""]
    return lines + body + [""]


def write_page(path: Path, args, runs: list[dict], results: dict, training_figs: list[Path],
               training_missing: list[str], fig_dir: Path, command: str = "scripts/reproduce_paper.py") -> None:
    """The results page at ``path``: the settings, the claims table, the figures (linked from ``fig_dir``), the
    evaluations and the training convergence; ``command`` is how the page says it was produced."""
    rel = os.path.relpath(fig_dir, path.parent)
    lines = ["# Results: the seed paper's figures, reproduced", ""]
    lines.append(f"Produced by `{command}{' --quick' if args.quick else ''}` on "
                 f"{_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} at commit {git_commit()}, "
                 f"backend {args.backend}, {args.workers or os.cpu_count()} workers.")
    lines.append("")
    if args.quick:
        lines += ["**Quick mode: a smoke test of the pipeline with tiny budgets (2 seeds, 4 s measured per point, "
                  "two values per axis). Its numbers mean nothing.**", ""]
    if args.seeds or args.duration or args.warmup is not None or args.policies:
        same = "as in the sweep files"
        lines += [f"**Reduced budgets**: seeds {args.seeds or same}, measured "
                  f"{f'{args.duration:g} s' if args.duration else same}, warm-up "
                  f"{f'{args.warmup:g} s' if args.warmup is not None else same}, policies "
                  f"{args.policies or same} (the sweep files keep the full settings).", ""]
    lines += [f"The proposed policy is `{args.proposed}`"
              + (" (the VoI heuristic standing in for the paper's VoI-MADDPG until a trained checkpoint exists)"
                 if args.proposed == "voi" else "") + "; the benchmarks are `dou_lite` (Benchmark 1, Dou et al.) and "
              "`liu_lite` (Benchmark 2, Liu et al., without the RIS), reconstructed in MODEL 12.", ""]
    lines += ["| sweep | settings | points ok | points failed | wall time |", "|---|---|---|---|---|"]
    for r in runs:
        lines.append(f"| {r['name']} | {r['settings']} | {r['ok_total']} | {r['failed_total']} | "
                     f"{r['wall_s'] / 60:.1f} min |")
    lines += ["", "## The paper's claims beside ours", "",
              "Relative change of the proposed policy against each benchmark, paired on the same configuration and "
              "seed: mean(proposed − benchmark) / mean(benchmark) over the sweep's points, with a 95 % Student-t "
              "CI of that ratio by the delta method (the benchmark's own variation and its correlation with the "
              "difference included; `isac_cosim/experiments/stats.py::ratio_ci95`). *Range over the axis*: the "
              "same ratio per axis value. *Sign as claimed*: the CI lies on "
              "the side of zero the paper claims (TTC up, CRB and CR down); *opposite*: on the other side; *not "
              "significant*: it contains zero.", ""]
    lines += claims_table(results, args.proposed)
    lines += ["", QUALITATIVE, ""]
    for r in runs:
        lines += [f"## {r['title']}", "", f"Sweep file `{os.path.relpath(r['source'], REPO)}`; mean ± 95 % CI over "
                  f"seeds, one line per policy.", ""]
        for f in r["figures"]:
            lines.append(f"![{f.stem}]({rel}/{f.name})")
            lines.append("")
    if args.evaluation:
        lines += ["## Policy evaluations", ""]
        for ev in args.evaluation:
            lines += evaluation_section(Path(ev), fig_dir, rel)
    if not args.quick:
        lines += budget_section(path)
    lines += ["## Training convergence (paper Figs. 1, 3 e–f, 4)", ""]
    if training_figs:
        for f in training_figs:
            if f.suffix == ".png":
                lines += [f"![{f.stem}]({rel}/{f.name})", ""]
        if training_missing:
            lines += [f"Not drawn (their columns are not in the training logs): {', '.join(training_missing)}.", ""]
    else:
        lines += ["No training run given (`--training DIR`): the learned policy and its learning curves do not "
                  "exist yet.", ""]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The reproduction's options (the same for ``isac-cosim reproduce`` and ``scripts/reproduce_paper.py``)."""
    ap.add_argument("--quick", action="store_true", help="tiny budgets: a smoke test of the whole chain")
    ap.add_argument("--out", help="where sweeps and figures go (default: runs/paper, or runs/paper_quick)")
    ap.add_argument("--workers", type=int, help="points at once (default: the number of cores)")
    ap.add_argument("--backend", default="local", choices=("local", "ray"))
    ap.add_argument("--resume", action="store_true", help="continue the sweeps in --out")
    ap.add_argument("--training", help="a training run folder with learning-curve CSVs (convergence figures)")
    ap.add_argument("--evaluation", action="append", default=[], metavar="DIR",
                    help="an `isac-cosim evaluate` folder whose tables and figure go on the page (repeatable)")
    ap.add_argument("--results-md", help="the results page (default: docs/results.md; --quick: OUT/results.md)")
    ap.add_argument("--proposed", default="voi", help="the policy the claims are about (default voi; ckpt:PATH "
                    "for a trained one)")
    ap.add_argument("--seeds", type=int, help="fewer seeds than the sweep files")
    ap.add_argument("--duration", type=float, help="a shorter measured window [s] than the sweep files")
    ap.add_argument("--warmup", type=float, help="another warm-up [s] than the sweep files")
    ap.add_argument("--policies", help="comma-separated subset of the sweep files' policies (fewer points)")
    ap.add_argument("--sweeps", default=str(SWEEPS), help="folder of sweep files, of which the fig*.yaml ones run "
                    "(default: the urban_4lane ones)")


def run(args: argparse.Namespace, prog: str = "reproduce_paper", command: str = "scripts/reproduce_paper.py") -> int:
    """Run the reproduction (module docstring) with the options of :func:`add_arguments`. Exit code 0, 1 when a figure
    file is missing, 2 for bad input (a line ``PROG: error: ...`` on stderr); ``command`` heads the page."""
    from rich.console import Console

    from isac_cosim.errors import UserError
    from isac_cosim.experiments.cli import run_sweep_with_progress
    from isac_cosim.experiments.figures import expected_sweep_figures, plot_sweep, plot_training
    from isac_cosim.experiments.results import read_results
    from isac_cosim.experiments.sweep import load_sweep, read_sweep_file

    out = Path(args.out) if args.out else REPO / "runs" / ("paper_quick" if args.quick else "paper")
    fig_dir = out / "figures"
    page = Path(args.results_md) if args.results_md else (out / "results.md" if args.quick
                                                         else REPO / "docs" / "results.md")
    console = Console(stderr=True, soft_wrap=True)
    policies = [p for p in args.policies.split(",") if p] if args.policies else None
    if policies and not args.quick and args.proposed not in policies:
        print(f"{prog}: error: --policies {args.policies}: must include the proposed policy "
              f"{args.proposed!r} (--proposed)", file=sys.stderr)
        return 2
    for ev in args.evaluation:
        if not (Path(ev) / "results.md").is_file():
            print(f"{prog}: error: --evaluation {ev}: no results.md (expected an `isac-cosim evaluate` "
                  "--out folder)", file=sys.stderr)
            return 2
    files = sorted(Path(args.sweeps).glob(PAPER_SWEEPS))
    if not files:
        print(f"{prog}: no sweep files ({PAPER_SWEEPS}) in {args.sweeps}", file=sys.stderr)
        return 2
    try:
        sweeps = []
        for f in files:
            data = read_sweep_file(f)
            data = quick_variant(data, args.proposed) if args.quick else shrink(data, args.seeds, args.duration,
                                                                                 args.warmup, policies)
            name = str(data.get("name") or f.stem)
            sweeps.append((f, load_sweep(f, data, out / name)))
    except UserError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    runs: list[dict] = []
    results: dict[str, tuple[list[dict], dict]] = {}
    missing: list[str] = []
    t_all = time.perf_counter()
    for f, sweep in sweeps:
        sweep_out = out / sweep.name
        resume = args.resume or args.quick
        if args.quick and (sweep_out / "sweep.json").exists():
            shutil.rmtree(sweep_out)
        outcome = run_sweep_with_progress(sweep, sweep_out, console, backend=args.backend, workers=args.workers,
                                          resume=resume)
        rows, meta = read_results(sweep_out)
        if meta is None:  # run_sweep writes sweep.json first
            print(f"{prog}: error: {sweep_out}: no sweep.json", file=sys.stderr)
            return 2
        results[sweep.name] = (rows, meta)
        figs = [p for p in plot_sweep(rows, meta, fig_dir) if p.suffix == ".png"]
        for name in expected_sweep_figures(meta):
            for ext in (".png", ".pdf"):
                p = (fig_dir / name).with_suffix(ext)
                if not p.is_file() or p.stat().st_size == 0:
                    missing.append(str(p))
        status = {r["point_id"]: r["status"] for r in rows}
        ok_total = sum(1 for v in status.values() if v == "ok")
        runs.append({"name": sweep.name, "title": sweep.title, "source": str(f), "settings": _settings(sweep),
                     "ok_total": ok_total, "failed_total": len(status) - ok_total,
                     "wall_s": outcome.total_wall_s,
                     "figures": figs})
        console.print(f"{sweep.name}: {outcome.ok} ok, {outcome.failed} failed, {outcome.skipped} skipped in "
                      f"{outcome.wall_s:.0f} s; {len(figs)} figures")
    training_figs: list[Path] = []
    training_missing: list[str] = []
    if args.training:
        training_figs, training_missing = plot_training(args.training, fig_dir)
    if not args.quick:
        docs_figs = page.parent / "figures" / "results"
        docs_figs.mkdir(parents=True, exist_ok=True)
        for r in runs:
            for p in r["figures"]:
                shutil.copy(p, docs_figs / p.name)
        for p in training_figs:
            if p.suffix == ".png":
                shutil.copy(p, docs_figs / p.name)
        fig_dir = docs_figs
    write_page(page, args, runs, results, training_figs, training_missing, fig_dir, command)
    console.print(f"results page: {page}; figures: {fig_dir}; total {time.perf_counter() - t_all:.0f} s")
    if missing:
        console.print("[red]missing figure files:[/] " + ", ".join(missing))
        return 1
    return 0


def add_commands(sub, parser_class) -> None:
    """Register ``isac-cosim reproduce`` (the options of :func:`add_arguments`)."""
    p = sub.add_parser("reproduce", help="run the paper's sweeps, draw its figures and write the results page",
                       description="Run every paper sweep file (fig*.yaml in --sweeps), draw every figure, check "
                       "that each expected figure file exists, and write the results page with the paper's claims "
                       "beside the measured paired changes. Exit code 0, 1 when a figure file is missing, 2 for bad "
                       "input. --quick: a smoke test of the whole chain with tiny budgets.")
    add_arguments(p)
    p.set_defaults(handler=_cmd_reproduce)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    return run(args, prog="isac-cosim reproduce", command="isac-cosim reproduce")

