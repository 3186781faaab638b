"""Information against safety: request orderings compared at equal request budgets (MODEL 8, issue 19).

Input: the rows of a sweep over ``control.request_budget`` (``sumo_scenarios/urban_4lane/sweeps/budget.yaml``) and
those of its references that make no requests (``budget_refs.yaml``: ``none``, ``genie``), as
:func:`isac_cosim.experiments.results.read_results` gives them. For every (ordering, budget) cell, over its seeds:

* the information delivered, **HDV reports per CAV-second** = ``hdv_estimates_delivered / (cavs_mean ·
  sim_seconds)`` (mean and 95 % Student-t CI);
* the CR ratio and the 5th-percentile TTC (mean and CI);
* the paired relative change of the CR ratio against ``random`` at the same budget and against ``none`` (same seed:
  common random numbers, :func:`isac_cosim.experiments.compare.relative_change`), and the paired difference of the
  5th-percentile TTC against ``random`` at the same budget (seconds).

The cells are the groups of the runs' DataFrame by (ordering, budget); the pairs are merges on the seed.
:func:`plot_tradeoff` draws CR ratio and p5 TTC against the reports per CAV-second, one line per ordering through
its budgets (1, 2, 4, … , auto), with the references as horizontal bands; :func:`tradeoff_markdown` writes the table.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from isac_cosim.experiments.compare import RelativeChange, relative_change
from isac_cosim.experiments.figures import MARKERS, _plt, _policy_label, _save
from isac_cosim.experiments.labels import metric_label
from isac_cosim.experiments.stats import mean_ci95
from isac_cosim.experiments.tables import column, numbers, one_per_key, runs_frame

AXIS = "control.request_budget"
REPORTS = "hdv_reports_per_cav_s"
"""The derived x quantity: HDV reports delivered per CAV-second."""
REFERENCES = ("none", "genie")
ORDER = ("random", "aoi", "nearest", "ttc", "voi", "voi_decision", "voi_decision (DL_th 0)", "all")
"""Orderings in the table's and the legend's order (others follow, alphabetically)."""


def reports_per_cav_s(row: dict) -> float:
    """HDV reports delivered per CAV-second of one run (NaN when a column is missing or there was no CAV)."""
    return float(reports_column(runs_frame([row])).iloc[0])


def reports_column(runs: pd.DataFrame) -> pd.Series:
    """:data:`REPORTS` of every run of ``runs``: ``hdv_estimates_delivered / (cavs_mean · sim_seconds)``, NaN where
    a column is missing or there was no CAV."""
    cav_seconds = numbers(column(runs, "cavs_mean")) * numbers(column(runs, "sim_seconds"))
    return (numbers(column(runs, "hdv_estimates_delivered")) / cav_seconds).where(cav_seconds > 0)


@dataclass(frozen=True)
class Estimate:
    """Mean over seeds with the half-width of its 95 % CI (NaN for one seed)."""

    mean: float
    ci: float
    n: int

    @classmethod
    def of(cls, values: Sequence[float]) -> Estimate:
        """Mean, 95 % Student-t half-width and count of the finite ``values`` (``stats.mean_ci95``)."""
        return cls(*mean_ci95(values))


@dataclass(frozen=True)
class Cell:
    """One ordering at one budget (``budget`` "—" for a reference that makes no requests)."""

    policy: str
    budget: Any
    reports: Estimate
    cr: Estimate
    ttc_p05_s: Estimate
    vs_random: RelativeChange | None
    vs_none: RelativeChange | None
    ttc_p05_vs_random_s: Estimate | None = None
    """Paired difference of the p5 TTC against ``random`` at the same budget (mean over seeds, 95 % CI)."""


def _budget_key(b: Any) -> tuple:
    return (0, float(b)) if isinstance(b, (int, float)) and not isinstance(b, bool) else (1, str(b))


def _policy_key(p: str) -> tuple:
    return (ORDER.index(p), p) if p in ORDER else (len(ORDER), p)


def _finished(rows: pd.DataFrame | Iterable[dict]) -> pd.DataFrame:
    """The runs with status ok, with their :data:`REPORTS`."""
    runs = runs_frame(rows)
    runs = runs[column(runs, "status") == "ok"]
    return runs.assign(**{REPORTS: reports_column(runs)})


def _python(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _paired_difference(runs: pd.DataFrame, reference: pd.DataFrame | None, metric: str) -> Estimate:
    """Mean and CI of ``metric`` of ``runs`` minus that of ``reference`` on the same seed (the reference's last run
    of a seed counts)."""
    if reference is None:
        return Estimate.of([])
    base = one_per_key(reference.reindex(columns=["seed", metric]), ["seed"])
    pairs = runs.reindex(columns=["seed", metric]).merge(base, on="seed", how="inner", suffixes=("", " (reference)"))
    return Estimate.of((numbers(pairs[metric]) - numbers(pairs[f"{metric} (reference)"])).to_numpy())


def _estimates(runs: pd.DataFrame) -> tuple[Estimate, Estimate, Estimate]:
    """(reports, CR ratio, p5 TTC) of the runs of one cell."""
    reports, cr, ttc = (Estimate.of(numbers(column(runs, c)).to_numpy()) for c in (REPORTS, "cr_ratio", "ttc_p05_s"))
    return reports, cr, ttc


def tradeoff_cells(rows: pd.DataFrame | Iterable[dict], refs: pd.DataFrame | Iterable[dict] = (),
                   axis: str = AXIS) -> list[Cell]:
    """The cells of the budget sweep ``rows`` (status ok; one per ordering and budget, a run without a budget left
    out), then one per reference policy of ``refs``."""
    ok, ref_ok = _finished(rows), _finished(refs)
    none_rows = ref_ok[column(ref_ok, "policy") == "none"]
    by_cell = {(policy, _python(b)): sel
               for (policy, b), sel in ok.groupby([column(ok, "policy"), column(ok, axis)], sort=False)}
    cells: list[Cell] = []
    for policy, b in sorted(by_cell, key=lambda key: (_policy_key(key[0]), _budget_key(key[1]))):
        sel = by_cell[(policy, b)]
        vs_random = ttc_diff = None
        if policy != "random":
            vs_random = relative_change(ok, policy, "random", "cr_ratio", [axis], where={axis: b})
            ttc_diff = _paired_difference(sel, by_cell.get(("random", b)), "ttc_p05_s")
        vs_none = None
        if not none_rows.empty:  # pair on the seed alone: `none` does not depend on the budget
            pooled = pd.concat([none_rows.assign(**{axis: b}), sel])
            vs_none = relative_change(pooled, policy, "none", "cr_ratio", [axis], where={axis: b}, dedupe=False)
        cells.append(Cell(policy, b, *_estimates(sel), vs_random, vs_none, ttc_diff))
    by_ref = dict(list(ref_ok.groupby(column(ref_ok, "policy"), sort=False)))
    for policy in sorted(by_ref, key=lambda p: (REFERENCES.index(p) if p in REFERENCES else len(REFERENCES), p)):
        vs_none = None
        if policy != "none" and not none_rows.empty:
            vs_none = relative_change(ref_ok, policy, "none", "cr_ratio", [], dedupe=False)
        cells.append(Cell(policy, "—", *_estimates(by_ref[policy]), None, vs_none))
    return cells


def _pm(e: Estimate, scale: float = 1.0, digits: int = 2) -> str:
    if not math.isfinite(e.mean):
        return "—"
    if not math.isfinite(e.ci):
        return f"{e.mean * scale:.{digits}f}"
    return f"{e.mean * scale:.{digits}f} ± {e.ci * scale:.{digits}f}"


def _signed(e: Estimate) -> str:
    if not math.isfinite(e.mean):
        return "—"
    return f"{e.mean:+.2f}" + (f" ± {e.ci:.2f}" if math.isfinite(e.ci) else "")


def _rel(c: RelativeChange | None) -> str:
    if c is None or c.n == 0 or not math.isfinite(c.mean):
        return "—"
    half = (c.ci_high - c.ci_low) / 2 if math.isfinite(c.ci_high) else math.nan
    return f"{100 * c.mean:+.0f} %" + (f" ± {100 * half:.0f}" if math.isfinite(half) else "")


def tradeoff_markdown(cells: Sequence[Cell]) -> str:
    """The table: one row per cell, CR in units of 10⁻⁴, paired changes in % with their 95 % CI half-width."""
    lines = ["| ordering | budget | seeds | HDV reports per CAV-s | CR ratio [10⁻⁴] | p5 TTC [s] | ΔCR vs random "
             "(same budget) | Δ p5 TTC vs random [s] | ΔCR vs none |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c in cells:
        d_ttc = "—" if c.ttc_p05_vs_random_s is None else _signed(c.ttc_p05_vs_random_s)
        lines.append(f"| `{c.policy}` | {c.budget} | {c.cr.n} | {_pm(c.reports, digits=1)} | {_pm(c.cr, 1e4, 1)} | "
                     f"{_pm(c.ttc_p05_s)} | {_rel(c.vs_random)} | {d_ttc} | {_rel(c.vs_none)} |")
    return "\n".join(lines) + "\n"


def plot_tradeoff(cells: Sequence[Cell], out_png: str | Path, title: str | None = None) -> list[Path]:
    """Two panels (CR ratio, p5 TTC) against HDV reports per CAV-second; one line per ordering through its budgets
    with 95 % CIs on both axes, each point labelled with its budget; references as horizontal bands. Writes the
    PNG and a PDF beside it; returns both paths."""
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    plt = _plt()
    out_png = Path(out_png)
    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.4), constrained_layout=True)
    panels = (("cr", "cr_ratio"), ("ttc_p05_s", "ttc_p05_s"))
    orderings = [p for p in dict.fromkeys(c.policy for c in cells if c.budget != "—")]
    refs = [c for c in cells if c.budget == "—"]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (attr, metric) in zip(axes, panels):
        for k, policy in enumerate(orderings):
            pts = [c for c in cells if c.policy == policy and c.budget != "—"]
            xs = [c.reports.mean for c in pts]
            ys = [getattr(c, attr).mean for c in pts]
            ax.errorbar(xs, ys, xerr=[c.reports.ci for c in pts], yerr=[getattr(c, attr).ci for c in pts],
                        marker=MARKERS[k % len(MARKERS)], color=colors[k % len(colors)], capsize=2, lw=1.3,
                        label=_policy_label(policy))
            for c, x, y in zip(pts, xs, ys):
                ax.annotate(str(c.budget), (x, y), textcoords="offset points", xytext=(3, 3), fontsize=6.5,
                            color=colors[k % len(colors)])
        for j, c in enumerate(refs):
            e = getattr(c, attr)
            color = ("0.35", "tab:green", "0.6")[min(j, 2)]
            ax.axhline(e.mean, color=color, ls="--", lw=1.0, label=f"{_policy_label(c.policy)} (no requests)")
            if math.isfinite(e.ci):
                ax.axhspan(e.mean - e.ci, e.mean + e.ci, color=color, alpha=0.12, lw=0)
        ax.set_xscale("log")
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("HDV reports delivered per CAV-second (log scale)")
        ax.set_ylabel(metric_label(metric))
        ax.grid(True, alpha=0.3, which="both")
    axes[0].legend(fontsize=7.5, ncol=2, loc="upper left")
    if title:
        fig.suptitle(title, fontsize=10)
    files = _save(fig, out_png)
    plt.close(fig)
    return files


__all__ = ["AXIS", "Cell", "Estimate", "REPORTS", "plot_tradeoff", "reports_per_cav_s", "tradeoff_cells",
           "tradeoff_markdown"]
