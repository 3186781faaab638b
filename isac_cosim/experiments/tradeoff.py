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

:func:`plot_tradeoff` draws CR ratio and p5 TTC against the reports per CAV-second, one line per ordering through
its budgets (1, 2, 4, … , auto), with the references as horizontal bands; :func:`tradeoff_markdown` writes the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from isac_cosim.experiments.compare import RelativeChange, relative_change
from isac_cosim.experiments.figures import MARKERS, _plt, _policy_label, _save
from isac_cosim.experiments.labels import metric_label
from isac_cosim.experiments.stats import mean_ci95

AXIS = "control.request_budget"
REPORTS = "hdv_reports_per_cav_s"
"""The derived x quantity: HDV reports delivered per CAV-second."""
REFERENCES = ("none", "genie")
ORDER = ("random", "aoi", "nearest", "ttc", "voi", "voi_decision", "voi_decision (DL_th 0)", "all")
"""Orderings in the table's and the legend's order (others follow, alphabetically)."""


def reports_per_cav_s(row: dict) -> float:
    """HDV reports delivered per CAV-second of one run (NaN when a column is missing or there was no CAV)."""
    try:
        den = float(row["cavs_mean"]) * float(row["sim_seconds"])
        return float(row["hdv_estimates_delivered"]) / den if den > 0 else math.nan
    except (KeyError, TypeError, ValueError):
        return math.nan


@dataclass(frozen=True)
class Estimate:
    """Mean over seeds with the half-width of its 95 % CI (NaN for one seed)."""

    mean: float
    ci: float
    n: int

    @classmethod
    def of(cls, values: Sequence[float]) -> "Estimate":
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


def tradeoff_cells(rows: Sequence[dict], refs: Sequence[dict] = (), axis: str = AXIS) -> list[Cell]:
    """The cells of the budget sweep ``rows`` (status ok), then one per reference policy of ``refs``."""
    ok = [dict(r, **{REPORTS: reports_per_cav_s(r)}) for r in rows if r.get("status") == "ok"]
    ref_ok = [dict(r, **{REPORTS: reports_per_cav_s(r)}) for r in refs if r.get("status") == "ok"]
    none_rows = [r for r in ref_ok if r.get("policy") == "none"]
    cells: list[Cell] = []
    budgets = sorted({r.get(axis) for r in ok}, key=_budget_key)
    for policy in sorted({r["policy"] for r in ok}, key=_policy_key):
        for b in budgets:
            sel = [r for r in ok if r["policy"] == policy and r.get(axis) == b]
            if not sel:
                continue
            vs_random = ttc_diff = None
            if policy != "random":
                vs_random = relative_change(ok, policy, "random", "cr_ratio", [axis], where={axis: b})
                base = {r["seed"]: r.get("ttc_p05_s") for r in ok if r["policy"] == "random" and r.get(axis) == b}
                ttc_diff = Estimate.of([r["ttc_p05_s"] - base[r["seed"]] for r in sel
                                        if base.get(r["seed"]) is not None and r.get("ttc_p05_s") is not None])
            vs_none = None
            if none_rows:  # pair on the seed alone: `none` does not depend on the budget
                pooled = [dict(r, **{axis: b}) for r in none_rows] + sel
                vs_none = relative_change(pooled, policy, "none", "cr_ratio", [axis], where={axis: b}, dedupe=False)
            cells.append(Cell(policy, b, Estimate.of([r[REPORTS] for r in sel]),
                              Estimate.of([r.get("cr_ratio") for r in sel]),
                              Estimate.of([r.get("ttc_p05_s") for r in sel]), vs_random, vs_none, ttc_diff))
    for policy in sorted({r["policy"] for r in ref_ok}, key=lambda p: (REFERENCES.index(p) if p in REFERENCES
                                                                        else len(REFERENCES), p)):
        sel = [r for r in ref_ok if r["policy"] == policy]
        vs_none = None
        if policy != "none" and none_rows:
            vs_none = relative_change(ref_ok, policy, "none", "cr_ratio", [], dedupe=False)
        cells.append(Cell(policy, "—", Estimate.of([r[REPORTS] for r in sel]),
                          Estimate.of([r.get("cr_ratio") for r in sel]),
                          Estimate.of([r.get("ttc_p05_s") for r in sel]), None, vs_none))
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
