"""``isac-cosim evaluate``: every policy on the same seeds, in parallel processes, with 95 % confidence intervals.

An evaluation is a sweep without axes: each (policy, seed) is a sweep point (:func:`evaluation_points`), run by the
sweep's executor (:func:`~isac_cosim.experiments.executor.run_points`: a normal run, ``runner.prepare`` +
``runner.execute``, in its own process, since libsumo holds one simulation per process), writing
``OUT/runs/<policy>-seed<k>/`` and ``OUT/points/<point_id>.json``, with the sweep's resume rule
(:func:`~isac_cosim.experiments.executor.finished_result`) and failure rule (a failed run is recorded, the others
finish). The finished runs are aggregated per policy into ``results.csv`` and ``results.json`` (mean and 95 % CI
half-width across seeds of every metric in :data:`METRICS`; the failed runs with their errors), printed as a table,
and drawn as a bar chart with error bars (``results.png``); the paired differences to the reference policy on the
same seeds go to ``results.json`` and ``results_paired.png``, their relative changes (with the delta-method CI of a
ratio of paired means) to ``results.json`` and the paired table of ``results.md``. The statistics are computed on
tables of the runs (:func:`runs_table`, :func:`paired_runs`) grouped by policy.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from isac_cosim.config import Config, to_dict
from isac_cosim.experiments.executor import OnPoint, run_points
from isac_cosim.experiments.stats import mean_ci95_table, ratio_ci95
from isac_cosim.experiments.sweep import Point, point_id
from isac_cosim.experiments.tables import numbers, one_per_key
from isac_cosim.jsonio import finite

METRICS = ("cr_ratio", "ttc_mean_s", "ttc_p05_s", "tet_s_per_veh_h", "collisions", "cutin_conflicts", "rear_cr_ratio",
           "delivery_ratio", "sumo_override_ratio", "voi_selected_median_bits", "crb_theta_mean_rad2",
           "crb_d_mean_m2", "sum_rate_mbps", "rate_outage")
"""Per-policy statistics of ``results.*`` (MODEL 7.5, 8: CR ratio, mean and 5th-percentile TTC, TET, collision
events, cut-in conflicts, rear CR ratio, delivery ratio, SUMO override ratio, median selected VoI, mean CRB θ and d,
sum rate and rate-constraint outage). ``results.json`` also holds the per-seed runs and the
paired differences to the reference policy (``none`` when evaluated, else the first) with their relative changes."""


def evaluation_points(scenario: str, policies: Sequence[str], seeds: Sequence[int], config: Config, out: Path,
                      route_files: Sequence[str] | None = None, duration_s: float | None = None) -> list[Point]:
    """The (policy, seed) runs of an evaluation as sweep points (seed-major, as they are started), each in
    ``out/runs/<policy>-seed<k>``; the duration override is part of each point's id."""
    routes = tuple(route_files) if route_files else None
    points = []
    for seed in seeds:
        cfg = to_dict(dataclasses.replace(config, seed=seed))
        for policy in policies:
            points.append(Point(point_id(str(scenario), routes, cfg, policy, duration_s), str(scenario), routes, cfg,
                                policy, seed, str(out / "runs" / f"{_safe(policy)}-seed{seed}"),
                                duration_s=duration_s))
    return points


def split_results(points: Sequence[Point], results: dict[str, dict],
                  policies: Sequence[str]) -> tuple[dict[str, list[dict]], list[dict]]:
    """({policy: metrics of its finished runs, by seed}, [{policy, seed, run_dir, error} of each failed run]).

    A failed run is left out of the statistics (and out of the pairs on its seed) and listed instead."""
    per_run: dict[str, list[dict]] = {p: [] for p in policies}
    failed: list[dict[str, Any]] = []
    for p in points:
        r = results.get(p.point_id)
        if r is not None and r.get("status") == "ok":
            per_run[p.policy].append(r.get("metrics") or {})
        else:
            error = (r.get("error") or "failed") if r is not None else "no result"
            failed.append({"policy": p.policy, "seed": p.seed, "run_dir": p.run_dir, "error": error})
    for runs in per_run.values():
        runs.sort(key=lambda m: m.get("seed", 0))
    failed.sort(key=lambda f: (list(policies).index(f["policy"]), f["seed"]))
    return per_run, failed


def runs_table(results: dict[str, list[dict]]) -> pd.DataFrame:
    """The finished runs of ``results`` ({policy: metrics of its runs}) as one table: a row per run, with its policy
    and its metrics (seed among them)."""
    return pd.DataFrame.from_records([{**r, "policy": policy} for policy, runs in results.items() for r in runs])


def _statistics(table: pd.DataFrame, policies: Sequence[str]) -> dict[str, dict[str, dict[str, float]]]:
    """{policy: {metric: {mean, ci95, n}}} of a :func:`~isac_cosim.experiments.stats.mean_ci95_table` by policy (a
    policy or metric without a value: NaN, n = 0)."""
    found = table.to_dict("index")
    return {p: {m: dict(found.get((p, m), {"mean": math.nan, "ci95": math.nan, "n": 0})) for m in METRICS}
            for p in policies}


def aggregate(results: dict[str, list[dict]]) -> dict[str, dict[str, dict[str, float]]]:
    """{policy: {metric: {mean, ci95, n}}} over the seeds of each policy."""
    return _statistics(mean_ci95_table(runs_table(results), ["policy"], METRICS), list(results))


REFERENCE_SUFFIX = " (reference)"
"""Suffix of the reference's metric columns in :func:`paired_runs`."""


def paired_runs(results: dict[str, list[dict]], reference: str) -> pd.DataFrame:
    """Every run of a policy other than ``reference`` beside the reference's run on the same seed (runs without a
    partner left out): its policy, seed and metrics, then the reference's metrics with :data:`REFERENCE_SUFFIX`.
    Each policy's runs keep their order; a reference run repeated on a seed counts with its last."""
    runs = runs_table(results).reindex(columns=["policy", "seed", *METRICS])
    ref = one_per_key(runs[runs["policy"] == reference], ["seed"]).drop(columns="policy")
    return runs[runs["policy"] != reference].merge(ref, on="seed", how="inner", suffixes=("", REFERENCE_SUFFIX))


def paired_differences(results: dict[str, list[dict]], reference: str) -> dict[str, dict[str, dict[str, float]]]:
    """{policy: {metric: {mean, ci95, n}}} of (policy − reference) on the same seeds (common random numbers).

    All policies share SUMO's seed, demand and radio noise streams, so the per-seed difference removes most of the
    traffic variability that dominates the unpaired intervals.
    """
    pairs = paired_runs(results, reference)
    diffs = pd.DataFrame({"policy": pairs["policy"], **{m: numbers(pairs[m]) - numbers(pairs[m + REFERENCE_SUFFIX])
                                                        for m in METRICS}})
    return _statistics(mean_ci95_table(diffs, ["policy"], METRICS), [p for p in results if p != reference])


def relative_differences(results: dict[str, list[dict]],
                         reference: str) -> dict[str, dict[str, dict[str, float]]]:
    """{policy: {metric: {mean, ci95, n}}} of the relative change mean(policy − reference) / mean(reference) over
    the seeds both ran, with the 95 % CI half-width of the delta method
    (:func:`~isac_cosim.experiments.stats.ratio_ci95`: the uncertainty of the reference's mean included); NaN where
    the reference's mean is 0."""
    pairs = paired_runs(results, reference)
    out: dict[str, dict[str, dict[str, float]]] = {}
    for policy in (p for p in results if p != reference):
        own = pairs[pairs["policy"] == policy]
        out[policy] = {}
        for m in METRICS:
            y = numbers(own[m + REFERENCE_SUFFIX])
            mean, ci, n = ratio_ci95((numbers(own[m]) - y).to_numpy(), y.to_numpy())
            out[policy][m] = {"mean": mean, "ci95": ci, "n": n}
    return out


def write_results(out: Path, summary: dict, per_run: dict[str, list[dict]], paired: dict | None = None,
                  reference: str | None = None, failed: Sequence[dict] = ()) -> None:
    """``results.csv`` (per policy: mean and CI of every metric to 6 significant digits, finished seeds),
    ``results.json`` (and the per-seed runs, the paired differences, their relative changes
    (:func:`relative_differences`), ``failed_runs`` when a run failed) and ``results.md`` (the two tables, then the
    failed runs)."""
    columns = ["policy"] + [f"{m}_{k}" for m in METRICS for k in ("mean", "ci95")] + ["seeds"]
    table = pd.DataFrame([[policy] + [stats[m][k] for m in METRICS for k in ("mean", "ci95")] + [len(per_run[policy])]
                          for policy, stats in summary.items()], columns=columns)
    table.to_csv(out / "results.csv", index=False, float_format="%.6g", lineterminator="\r\n")
    relative = relative_differences(per_run, reference) if paired and reference in per_run else {}

    clean = finite
    payload: dict[str, Any] = {"metrics": list(METRICS),
               "policies": {p: {m: {k: clean(v) for k, v in d.items()} for m, d in s.items()}
                            for p, s in summary.items()},
               "paired_reference": reference,
               "paired_differences": {p: {m: {k: clean(v) for k, v in d.items()} for m, d in s.items()}
                                      for p, s in (paired or {}).items()},
               "relative_differences": {p: {m: {k: clean(v) for k, v in d.items()} for m, d in s.items()}
                                        for p, s in relative.items()},
               "runs": {p: [{k: clean(v) for k, v in r.items()} for r in runs] for p, runs in per_run.items()}}
    if failed:
        payload["failed_runs"] = list(failed)
    (out / "results.json").write_text(json.dumps(payload, indent=2))
    (out / "results.md").write_text(absolute_table_markdown(payload) + "\n" + paired_table_markdown(payload)
                                    + failed_runs_markdown(payload))


def failed_runs_markdown(payload: dict) -> str:
    """The failed runs of ``results.json`` (left out of both tables), one line each; empty when none failed."""
    failed = payload.get("failed_runs") or []
    if not failed:
        return ""
    lines = [f"\nFailed runs (not in the tables): {len(failed)}", ""]
    lines += [f"* `{f['policy']}` seed {f['seed']}: {f['error']} (`{f['run_dir']}`)" for f in failed]
    return "\n".join(lines) + "\n"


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
    reference) on the same seeds, the relative CR change mean(Δ)/mean(reference) ± its delta-method CI
    (``relative_differences``, :func:`relative_differences`), and the policy's own delivery ratio and SUMO override
    ratio; a first line with the reference's absolute values."""
    ref = payload.get("paired_reference")
    policies, paired = payload.get("policies", {}), payload.get("paired_differences", {})
    relative = payload.get("relative_differences", {})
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
    for policy, diffs in paired.items():
        cr = diffs["cr_ratio"]
        change = relative.get(policy, {}).get("cr_ratio", {})
        ratio, ci = change.get("mean"), change.get("ci95")
        rel = "—" if ratio is None or not math.isfinite(ratio) else f"{100 * ratio:+.0f} %" + (
            f" ± {100 * ci:.0f}" if ci is not None and math.isfinite(ci) else "")
        cells = [f"`{policy}`", pm(cr, 1e4, 2), rel] + [pm(diffs[m], s, d) for m, _, s, d in TABLE_COLUMNS[1:]]
        own = policies.get(policy, {})
        cells += [num(own.get("delivery_ratio", {}).get("mean"), 1, 3, False),
                  num(own.get("sumo_override_ratio", {}).get("mean"), 100, 2, False) + " %"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_results(out: Path, summary: dict) -> Path:
    """``OUT/results.png``: per policy the mean ± 95 % CI over the seeds of six metrics (CR, TTC, TET, delivery,
    rate) as bars."""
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


def evaluate(scenario: str, policies: Sequence[str], seeds: Sequence[int], config: Config, out: Path, *,
             route_files: Sequence[str] | None = None, duration_s: float | None = None, jobs: int | None = None,
             record: bool = False, resume: bool = False, backend: str = "local", ray_address: str | None = None,
             on_start: Callable[[int, int], None] | None = None, on_point: OnPoint | None = None) -> dict:
    """Run every policy on every seed (:func:`evaluation_points` on the sweep's executor, ``jobs`` at once on
    ``backend``) and write the results; returns {summary, paired, reference, failed, outcome}.

    A failed run is recorded (its point file and ``failed_runs`` in ``results.json``, listed in ``results.md``), the
    others finish, and the statistics cover the finished runs. With ``resume``, runs already finished in ``out``
    (:func:`~isac_cosim.experiments.executor.finished_result`) are reused instead of rerun: an interrupted or
    partly failed evaluation continues, and a policy added later (a new checkpoint) runs alone yet is paired with
    the earlier runs on the same seeds. ``on_start(to_run, reused)`` and ``on_point(task, result)`` as for
    :func:`~isac_cosim.experiments.executor.run_points`."""
    points = evaluation_points(scenario, policies, seeds, config, out, route_files, duration_s)
    outcome, results = run_points(points, out, record=record, command="evaluate", backend=backend, workers=jobs,
                                  resume=resume, ray_address=ray_address, on_start=on_start, on_point=on_point)
    per_run, failed = split_results(points, results, policies)
    summary = aggregate(per_run)
    reference = "none" if "none" in per_run else policies[0]
    paired = paired_differences(per_run, reference) if len(per_run) > 1 else {}
    write_results(out, summary, per_run, paired, reference, failed)
    plot_results(out, summary)
    plot_paired(out, paired, reference)
    return {"summary": summary, "paired": paired, "reference": reference, "failed": failed, "outcome": outcome}


def rewrite_tables(out: Path, figures: bool = True) -> dict:
    """Recompute the statistics and rewrite the tables (and figures) of a finished evaluation in ``out`` from the
    per-seed runs its ``results.json`` holds, without running anything: for an evaluation whose run folders are gone
    (a committed ``docs/eval/...``) after the statistics code changed. Returns {summary, paired, reference}."""
    payload = json.loads((out / "results.json").read_text())
    per_run = {p: [{k: (math.nan if v is None else v) for k, v in r.items()} for r in runs]
               for p, runs in payload["runs"].items()}
    reference = payload.get("paired_reference") or next(iter(per_run))
    summary = aggregate(per_run)
    paired = paired_differences(per_run, reference) if len(per_run) > 1 else {}
    write_results(out, summary, per_run, paired, reference, payload.get("failed_runs", ()))
    if figures:
        plot_results(out, summary)
        plot_paired(out, paired, reference)
    return {"summary": summary, "paired": paired, "reference": reference}


def _label(policy: str) -> str:
    return "ckpt:" + Path(policy[5:]).stem if policy.startswith("ckpt:") else policy


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
