"""``isac-cosim evaluate``: every policy on the same seeds, in parallel processes, with 95 % confidence intervals.

Each (policy, seed) job is a normal run (``runner.prepare`` + ``runner.execute``) in its own process (libsumo
holds one simulation per process), writing ``OUT/runs/<policy>-seed<k>/``. The results are aggregated per
policy into ``results.csv`` and ``results.json`` (mean and 95 % CI half-width across seeds of every metric in
:data:`METRICS`), printed as a table, and drawn as a bar chart with error bars (``results.png``); the paired
differences to the reference policy on the same seeds go to ``results.json`` and ``results_paired.png``.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Callable, Sequence

from isac_cosim.config import Config, load_config, to_dict
from isac_cosim.errors import UserError
from isac_cosim.experiments.stats import mean_ci95

METRICS = ("cr_ratio", "ttc_mean_s", "ttc_p05_s", "tet_s_per_veh_h", "collisions", "cutin_conflicts", "rear_cr_ratio",
           "delivery_ratio", "sumo_override_ratio", "voi_selected_median_bits", "crb_theta_mean_rad2",
           "crb_d_mean_m2", "sum_rate_mbps", "rate_outage")
"""Per-policy statistics of ``results.*`` (MODEL 7.5, 8: CR ratio, mean and 5th-percentile TTC, TET, collision
events, cut-in conflicts, rear CR ratio, delivery ratio, SUMO override ratio, median selected VoI, mean CRB θ and d,
sum rate and rate-constraint outage). ``results.json`` also holds the per-seed runs and the
paired differences to the reference policy (``none`` when evaluated, else the first)."""


@dataclass(frozen=True)
class Job:
    scenario: str
    route_files: tuple[str, ...] | None
    config: Config
    policy: str
    seed: int
    duration_s: float | None
    out_dir: str
    record: bool


def run_job(job: Job) -> dict:
    """One (policy, seed) run in this process; returns its metrics."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)
    from isac_cosim import runner

    cfg = dataclasses.replace(job.config, seed=job.seed)
    run = runner.prepare(job.scenario, cfg, list(job.route_files) if job.route_files else None, job.policy,
                         job.duration_s)
    metrics = runner.execute(run, Path(job.out_dir), argv=["evaluate", job.policy, str(job.seed)], record=job.record)
    return metrics


def aggregate(results: dict[str, list[dict]]) -> dict[str, dict[str, dict[str, float]]]:
    """{policy: {metric: {mean, ci95, n}}} over the seeds of each policy."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for policy, runs in results.items():
        out[policy] = {}
        for m in METRICS:
            mean, ci, n = mean_ci95(r.get(m) for r in runs)
            out[policy][m] = {"mean": mean, "ci95": ci, "n": n}
    return out


def paired_differences(results: dict[str, list[dict]], reference: str) -> dict[str, dict[str, dict[str, float]]]:
    """{policy: {metric: {mean, ci95, n}}} of (policy − reference) on the same seeds (common random numbers).

    All policies share SUMO's seed, demand and radio noise streams, so the per-seed difference removes most of the
    traffic variability that dominates the unpaired intervals.
    """
    ref = {r.get("seed"): r for r in results[reference]}
    out: dict[str, dict[str, dict[str, float]]] = {}
    for policy, runs in results.items():
        if policy == reference:
            continue
        out[policy] = {}
        for m in METRICS:
            diffs = [r[m] - ref[r["seed"]][m] for r in runs
                     if r.get("seed") in ref and _finite(r.get(m)) and _finite(ref[r["seed"]].get(m))]
            mean, ci, n = mean_ci95(diffs)
            out[policy][m] = {"mean": mean, "ci95": ci, "n": n}
    return out


def _finite(v) -> bool:  # noqa: ANN001
    return isinstance(v, (int, float)) and math.isfinite(v)


def write_results(out: Path, summary: dict, per_run: dict[str, list[dict]], paired: dict | None = None,
                  reference: str | None = None) -> None:
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["policy"] + [f"{m}_{k}" for m in METRICS for k in ("mean", "ci95")] + ["seeds"])
        for policy, stats in summary.items():
            w.writerow([policy] + [_fmt(stats[m][k]) for m in METRICS for k in ("mean", "ci95")]
                       + [len(per_run[policy])])

    def clean(v):  # noqa: ANN001, ANN202
        return None if isinstance(v, float) and not math.isfinite(v) else v

    payload = {"metrics": list(METRICS),
               "policies": {p: {m: {k: clean(v) for k, v in d.items()} for m, d in s.items()}
                            for p, s in summary.items()},
               "paired_reference": reference,
               "paired_differences": {p: {m: {k: clean(v) for k, v in d.items()} for m, d in s.items()}
                                      for p, s in (paired or {}).items()},
               "runs": {p: [{k: clean(v) for k, v in r.items()} for r in runs] for p, runs in per_run.items()}}
    (out / "results.json").write_text(json.dumps(payload, indent=2))
    (out / "results.md").write_text(absolute_table_markdown(payload) + "\n" + paired_table_markdown(payload))


ABSOLUTE_COLUMNS = (("cr_ratio", "CR [10⁻⁴]", 1e4, 2), ("ttc_mean_s", "mean TTC [s]", 1.0, 2),
                    ("ttc_p05_s", "p5 TTC [s]", 1.0, 2), ("crb_theta_mean_rad2", "CRB θ [10⁻⁶ rad²]", 1e6, 2),
                    ("crb_d_mean_m2", "CRB d [10⁻³ m²]", 1e3, 2), ("delivery_ratio", "delivery ratio", 1.0, 3),
                    ("collisions", "collisions", 1.0, 1))
"""Columns of the absolute table of ``results.md``: (metric, header, scale, decimals)."""


def absolute_table_markdown(payload: dict) -> str:
    """Per policy the mean ± 95 % CI across seeds of the main metrics (``results.json`` ``policies``)."""
    policies = payload.get("policies", {})
    header = ["policy", "seeds"] + [c[1] for c in ABSOLUTE_COLUMNS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for policy, stats in policies.items():
        cells = [f"`{policy}`", str(stats.get("cr_ratio", {}).get("n", "—"))]
        for metric, _, scale, digits in ABSOLUTE_COLUMNS:
            d = stats.get(metric, {})
            mean, ci = d.get("mean"), d.get("ci95")
            if mean is None or not math.isfinite(mean):
                cells.append("—")
            else:
                cells.append(f"{mean * scale:.{digits}f}" + (f" ± {ci * scale:.{digits}f}" if ci is not None
                                                             and math.isfinite(ci) else ""))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


TABLE_COLUMNS = (("cr_ratio", "Δ CR [10⁻⁴]", 1e4, 2), ("ttc_mean_s", "Δ mean TTC [s]", 1.0, 3),
                 ("ttc_p05_s", "Δ p5 TTC [s]", 1.0, 2), ("tet_s_per_veh_h", "Δ TET [s/veh·h]", 1.0, 1),
                 ("collisions", "Δ collisions", 1.0, 1), ("cutin_conflicts", "Δ cut-in conflicts", 1.0, 1),
                 ("rear_cr_ratio", "Δ rear CR [10⁻⁴]", 1e4, 2))
"""Paired-difference columns of ``results.md``: (metric, header, scale, decimals)."""


def paired_table_markdown(payload: dict) -> str:
    """The paired differences of ``results.json`` as a Markdown table: per policy mean ± 95 % CI of (policy −
    reference) on the same seeds, the relative CR change mean(Δ)/mean(reference), and the policy's own delivery
    ratio and SUMO override ratio; a first line with the reference's absolute values."""
    ref = payload.get("paired_reference")
    policies, paired = payload.get("policies", {}), payload.get("paired_differences", {})
    if not ref or ref not in policies:
        return "No paired reference.\n"

    def num(v: float | None, scale: float, digits: int, sign: bool = True) -> str:
        if v is None or not math.isfinite(v):
            return "—"
        return f"{v * scale:{'+' if sign else ''}.{digits}f}"

    def pm(d: dict, scale: float, digits: int) -> str:
        mean, ci = d.get("mean"), d.get("ci95")
        return f"{num(mean, scale, digits)} ± {num(ci, scale, digits, False)}" if mean is not None else "—"

    base = policies[ref]
    n = base["cr_ratio"]["n"]
    lines = [f"Reference `{ref}` (mean ± 95 % CI over {n} seeds): CR {num(base['cr_ratio']['mean'], 1e4, 2, False)}"
             f" ± {num(base['cr_ratio']['ci95'], 1e4, 2, False)} ×10⁻⁴, mean TTC "
             f"{num(base['ttc_mean_s']['mean'], 1, 2, False)} s, p5 TTC "
             f"{num(base['ttc_p05_s']['mean'], 1, 2, False)} s, TET "
             f"{num(base['tet_s_per_veh_h']['mean'], 1, 1, False)} s/veh·h, collisions "
             f"{num(base['collisions']['mean'], 1, 1, False)}, cut-in conflicts "
             f"{num(base['cutin_conflicts']['mean'], 1, 1, False)}, rear CR "
             f"{num(base['rear_cr_ratio']['mean'], 1e4, 2, False)} ×10⁻⁴.", ""]
    header = ["policy", TABLE_COLUMNS[0][1], "CR change"] + [c[1] for c in TABLE_COLUMNS[1:]] + [
        "delivery ratio", "SUMO override ratio"]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    ref_cr = base["cr_ratio"]["mean"]
    for policy, diffs in paired.items():
        cr = diffs["cr_ratio"]
        rel = "—"
        if cr.get("mean") is not None and ref_cr:
            ci = cr.get("ci95")
            rel = f"{100 * cr['mean'] / ref_cr:+.0f} %" + (f" ± {100 * ci / ref_cr:.0f}" if ci is not None else "")
        cells = [f"`{policy}`", pm(cr, 1e4, 2), rel] + [pm(diffs[m], s, d) for m, _, s, d in TABLE_COLUMNS[1:]]
        own = policies.get(policy, {})
        cells += [num(own.get("delivery_ratio", {}).get("mean"), 1, 3, False),
                  num(own.get("sumo_override_ratio", {}).get("mean"), 100, 2, False) + " %"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _fmt(v: float) -> str:
    return "" if not math.isfinite(v) else f"{v:.6g}"


def plot_results(out: Path, summary: dict) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = ("cr_ratio", "ttc_mean_s", "ttc_p05_s", "tet_s_per_veh_h", "delivery_ratio", "sum_rate_mbps")
    policies = list(summary)
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), constrained_layout=True)
    for ax, m in zip(axes.ravel(), shown):
        means = [summary[p][m]["mean"] for p in policies]
        cis = [summary[p][m]["ci95"] for p in policies]
        ax.bar(range(len(policies)), [0 if not math.isfinite(v) else v for v in means],
               yerr=[0 if not math.isfinite(c) else c for c in cis], capsize=4, color="#4C72B0")
        ax.set_xticks(range(len(policies)), [_label(p) for p in policies], rotation=35, ha="right")
        ax.set_title(m)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("policy comparison (mean ± 95 % CI across seeds)")
    path = out / "results.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_paired(out: Path, paired: dict, reference: str) -> Path | None:
    """Bar chart of the paired differences to the reference policy (the sharper comparison)."""
    if not paired:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = ("cr_ratio", "ttc_mean_s", "ttc_p05_s", "tet_s_per_veh_h")
    policies = list(paired)
    fig, axes = plt.subplots(1, 4, figsize=(15, 4), constrained_layout=True)
    for ax, m in zip(axes, shown):
        means = [paired[p][m]["mean"] for p in policies]
        cis = [paired[p][m]["ci95"] for p in policies]
        ax.bar(range(len(policies)), [0 if not math.isfinite(v) else v for v in means],
               yerr=[0 if not math.isfinite(c) else c for c in cis], capsize=4, color="#DD8452")
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_xticks(range(len(policies)), [_label(p) for p in policies], rotation=35, ha="right")
        ax.set_title(f"Δ {m}")
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"paired difference to {reference} on the same seeds (mean ± 95 % CI)")
    path = out / "results_paired.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def finished_metrics(job: Job) -> dict | None:
    """The metrics of an earlier run of exactly this job in ``job.out_dir``, or None when it must run (again).

    Reused only when that run finished (no ``error``, not ``interrupted``) with the same policy, seed, duration,
    resolved configuration (its ``config.yaml`` read through the loader, so a key added to the schema since then
    counts as its default) and input files (SHA-256 in its manifest). A changed checkpoint file or changed code is
    not detected: start a new ``--out`` after changing either."""
    from isac_cosim.runner import sha256_of  # runner loads torch: imported in the worker, after the thread setting

    d = Path(job.out_dir)
    try:
        metrics = json.loads((d / "metrics.json").read_text())
        man = json.loads((d / "manifest.json").read_text())
        # through the loader: a key added to the schema since that run compares as its default
        cfg = to_dict(load_config(d / "config.yaml"))
    except (OSError, ValueError, UserError):
        return None
    if metrics.get("interrupted") or metrics.get("error") or metrics.get("policy") != job.policy \
            or metrics.get("seed") != job.seed or man.get("duration_s") != job.duration_s:
        return None
    if json.loads(json.dumps(cfg)) != json.loads(json.dumps(to_dict(dataclasses.replace(job.config, seed=job.seed)))):
        return None
    try:
        if any(sha256_of(Path(f)) != h for f, h in man.get("inputs", {}).items()):
            return None
    except OSError:
        return None
    if job.route_files and not all(any(Path(f).resolve() == Path(r).resolve() for f in man.get("inputs", {}))
                                   for r in job.route_files):
        return None
    return metrics


def evaluate(scenario: str, policies: Sequence[str], seeds: Sequence[int], config: Config, out: Path, *,
             route_files: Sequence[str] | None = None, duration_s: float | None = None, jobs: int | None = None,
             record: bool = False, on_done: Callable[[Job, dict], None] | None = None,
             resume: bool = False) -> dict:
    """Run every policy on every seed (processes in parallel) and write the results; returns the summary.

    With ``resume``, runs already finished in ``out/runs`` with the same settings (:func:`finished_metrics`) are
    reused instead of rerun: an interrupted evaluation continues, and a policy added later (a new checkpoint)
    runs alone yet is paired with the earlier runs on the same seeds."""
    out.mkdir(parents=True, exist_ok=True)
    work = [Job(str(scenario), tuple(route_files) if route_files else None, config, p, s, duration_s,
                str(out / "runs" / f"{_safe(p)}-seed{s}"), record) for s in seeds for p in policies]
    per_run: dict[str, list[dict]] = {p: [] for p in policies}
    if resume:
        todo = []
        for job in work:
            m = finished_metrics(job)
            if m is None:
                todo.append(job)
                continue
            per_run[job.policy].append(m)
            if on_done:
                on_done(job, m)
        work = todo
    n_jobs = max(1, min(jobs or os.cpu_count() or 1, len(work)))
    if n_jobs == 1:
        for job in work:
            m = run_job(job)
            per_run[job.policy].append(m)
            if on_done:
                on_done(job, m)
    else:
        with ProcessPoolExecutor(max_workers=n_jobs, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(run_job, job): job for job in work}
            for fut in as_completed(futures):
                job = futures[fut]
                m = fut.result()
                per_run[job.policy].append(m)
                if on_done:
                    on_done(job, m)
    for p in per_run:
        per_run[p].sort(key=lambda m: m.get("seed", 0))
    summary = aggregate(per_run)
    reference = "none" if "none" in per_run else policies[0]
    paired = paired_differences(per_run, reference) if len(per_run) > 1 else {}
    write_results(out, summary, per_run, paired, reference)
    plot_results(out, summary)
    plot_paired(out, paired, reference)
    return {"summary": summary, "paired": paired, "reference": reference}


def _label(policy: str) -> str:
    return "ckpt:" + Path(policy[5:]).stem if policy.startswith("ckpt:") else policy


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
