"""``isac-cosim figures``: publication figures from sweep results and from a training run's learning curves.

**Sweep results** (a sweep folder, or its ``results.parquet`` / ``results.csv``): for every study and every axis
of it, one figure with a panel per plotted metric (the sweep's ``plot``, else its ``metrics``, else
:data:`DEFAULT_PLOT`): the mean over seeds with its 95 % Student-t CI against the axis, one line per policy,
failed points left out. A study with several axes gets one row of panels per combination of its other axes.
Files: ``OUT/<sweep>_<study>_<axis>.png`` and ``.pdf``.

**A training run** (a folder with learning curves in ``*.csv``, as the MADDPG trainer writes them): the paper's
convergence figures. The reader is tolerant: column names are matched case-insensitively after dropping a
``train/`` or ``eval/`` prefix, against these names and aliases (first match wins):

========================  =========================================================================
canonical column          accepted names
========================  =========================================================================
x axis                    step, env_step, steps, global_step, frames, iteration, update; else episode;
                          else the row number
``reward``                reward, reward_mean, episode_reward, return
``ttc`` [s]               ttc, ttc_mean_s, ttc_s, mean_ttc_s
``cr``                    cr, cr_ratio
``crb``                   crb, crb_mean, crb_sum
``crb_theta`` [rad²]      crb_theta, crb_theta_mean_rad2
``crb_d`` [m²]            crb_d, crb_d_mean_m2
``kl`` [bit]              kl, kl_bits, kl_divergence, voi_bits, voi_selected_mean_bits
``spacing_error`` [m]     spacing_error, spacing_error_m, spacing_error_mean_m
``velocity_error`` [m/s]  velocity_error, velocity_error_mps, velocity_error_mean_mps
``accel`` [m/s²]          accel, accel_mps2, acceleration, acceleration_mps2
``input_accel`` [m/s²]    input_accel, input_accel_mps2, u, u_mps2
========================  =========================================================================

A ``policy`` (or ``label``, ``run``) column splits a file into one line per value; otherwise each file is one
line named after its stem (a training log of the proposed policy beside evaluation logs of the baselines gives the
paper's comparison). Figures: ``fig1_convergence`` (TTC, CRB, CR: paper Fig. 1), ``fig3ef_kl_spacing`` (KL,
spacing error: Fig. 3e–f), ``fig4_control`` (velocity error, acceleration, input acceleration: Fig. 4) and
``training_reward``; a figure whose columns are all absent is not drawn (and reported as missing).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from isac_cosim.errors import UserError
from isac_cosim.experiments.labels import metric_label
from isac_cosim.experiments.results import read_results
from isac_cosim.experiments.stats import mean_ci95

DEFAULT_PLOT = ("ttc_mean_s", "crb_theta_mean_rad2", "crb_d_mean_m2", "cr_ratio")
"""What a sweep that names neither ``plot`` nor ``metrics`` is drawn with (the paper's TTC and CRB, and CR)."""

MARKERS = "osD^v<>px*h"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path_png: Path) -> list[Path]:
    path_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path_png, dpi=130)
    pdf = path_png.with_suffix(".pdf")
    fig.savefig(pdf)
    return [path_png, pdf]


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text).strip("_")


def draw(path: str | Path, out: str | Path) -> list[Path]:
    """Every figure of ``path`` (sweep results or a training run) into ``out``; returns the files written."""
    p, out = Path(path), Path(out)
    if not p.exists():
        raise UserError(f"{p}: not found (expected a sweep folder, a results file or a training run folder)")
    if p.is_file() or (p / "results.parquet").is_file() or (p / "results.csv").is_file():
        rows, meta = read_results(p)
        return plot_sweep(rows, meta, out)
    if any(f.name != "results.csv" for f in p.glob("*.csv")):
        files, _missing = plot_training(p, out)
        return files
    raise UserError(f"{p}: no results.parquet / results.csv (sweep) and no learning-curve *.csv (training run)")


# --------------------------------------------------------------------------------------------- sweeps
def _infer_meta(rows: list[dict]) -> dict:
    fixed = {"study", "policy", "seed", "status", "error", "run_dir", "point_id", "wall_s"}
    cols = list(rows[0]) if rows else []
    studies = []
    for s in dict.fromkeys(r["study"] for r in rows):
        srows = [r for r in rows if r["study"] == s]
        axes = [c for c in cols if c not in fixed and any(r.get(c) is not None for r in srows)
                and len({r.get(c) for r in srows}) > 1 and c in _axis_like(cols, rows)]
        studies.append({"name": s, "title": s, "axes": [
            {"name": a, "label": a, "values": sorted({r[a] for r in srows if r.get(a) is not None}, key=str),
             "numeric": all(isinstance(r.get(a), (int, float)) for r in srows if r.get(a) is not None)}
            for a in axes]})
    return {"name": "sweep", "title": "sweep", "policies": list(dict.fromkeys(r["policy"] for r in rows)),
            "studies": studies, "metrics": None, "plot": None}


def _axis_like(cols: list[str], rows: list[dict]) -> set[str]:
    """Without sweep.json, axes are the columns between ``study`` and ``policy`` (the order results.* is written in)."""
    if "study" in cols and "policy" in cols:
        return set(cols[cols.index("study") + 1: cols.index("policy")])
    return set()


def _numeric_values(values: Sequence[Any]) -> bool:
    return bool(values) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _geometric(values: Sequence[float]) -> bool:
    v = sorted(float(x) for x in values)
    if len(v) < 3 or v[0] <= 0:
        return False
    ratios = [b / a for a, b in zip(v[:-1], v[1:])]
    return min(ratios) >= 1.9 and max(ratios) / min(ratios) < 1.05


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def sweep_series(rows: list[dict], axis: str, values: Sequence[Any], policy: str,
                 metric: str) -> list[tuple[Any, float, float, int]]:
    """[(axis value, mean, 95 % CI half-width, n)] of ``metric`` over the rows of ``policy`` at each axis value
    (values without a finite sample are left out; the half-width is NaN for n = 1)."""
    series = []
    for v in values:
        mean, ci, n = mean_ci95(r.get(metric) for r in rows if r["policy"] == policy and _same(r.get(axis), v))
        if n:
            series.append((v, mean, ci, n))
    return series


def plot_sweep(rows: list[dict], meta: dict | None, out: Path) -> list[Path]:
    """The sweep figures (see the module docstring); returns the PNG and PDF files written."""
    plt = _plt()
    meta = meta or _infer_meta(rows)
    ok = [r for r in rows if r.get("status") == "ok"]
    present = set(rows[0]) if rows else set()
    metrics = [m for m in (meta.get("plot") or meta.get("metrics") or DEFAULT_PLOT) if m in present]
    if not metrics:
        raise UserError(f"sweep {meta.get('name')}: none of the metrics to plot is in the results "
                        f"({', '.join(meta.get('plot') or meta.get('metrics') or DEFAULT_PLOT)})")
    policies = [p for p in meta.get("policies", []) if any(r["policy"] == p for r in ok)]
    policies += [p for p in dict.fromkeys(r["policy"] for r in ok) if p not in policies]
    colors = plt.get_cmap("tab10").colors
    files: list[Path] = []
    for study in meta["studies"]:
        srows = [r for r in ok if r.get("study") == study["name"]]
        if not srows:
            continue
        for axis in study["axes"]:
            others = [a for a in study["axes"] if a["name"] != axis["name"]]
            combos: list[tuple] = [()]
            for o in others:
                combos = [c + (v,) for c in combos for v in o["values"]]
            combos = [c for c in combos if any(all(_same(r.get(o["name"]), v) for o, v in zip(others, c))
                                               for r in srows)][:6]
            files += _sweep_figure(plt, meta, study, axis, others, combos, srows, metrics, policies, colors, out)
    return files


def _sweep_figure(plt, meta: dict, study: dict, axis: dict, others: list[dict], combos: list[tuple],
                  srows: list[dict], metrics: list[str], policies: list[str], colors, out: Path) -> list[Path]:
    values = list(axis["values"])
    numeric = _numeric_values(values)
    geometric = numeric and _geometric(values)
    xs = [float(v) for v in values] if numeric else list(range(len(values)))
    span = (max(xs) - min(xs)) if len(xs) > 1 else 1.0
    n_p = len(policies)
    fig, axs = plt.subplots(len(combos), len(metrics), figsize=(4.4 * len(metrics), 3.5 * len(combos) + 0.9),
                            squeeze=False, constrained_layout=True)
    seeds = sorted({r["seed"] for r in srows})
    handles: dict[str, Any] = {}
    for i, combo in enumerate(combos):
        crow = [r for r in srows if all(_same(r.get(o["name"]), v) for o, v in zip(others, combo))]
        for j, metric in enumerate(metrics):
            ax = axs[i][j]
            drawn = False
            positive = []
            for k, policy in enumerate(policies):
                px, pm, pc = [], [], []
                shift = (k - (n_p - 1) / 2) * 0.012
                x_of = dict(zip(map(repr, values), xs))
                for v, mean, ci, _ in sweep_series(crow, axis["name"], values, policy, metric):
                    x = x_of[repr(v)]
                    px.append(x * 2 ** (shift * 2) if geometric else x + shift * span)
                    pm.append(mean)
                    pc.append(0.0 if not math.isfinite(ci) else ci)
                if not px:
                    continue
                drawn = True
                positive += [m - c for m, c in zip(pm, pc)] + pm
                h = ax.errorbar(px, pm, yerr=pc, color=colors[k % len(colors)], marker=MARKERS[k % len(MARKERS)],
                                ms=4.5, lw=1.4, capsize=3, label=_policy_label(policy))
                handles.setdefault(policy, h)
            if not drawn:
                ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes, color="gray")
            elif min(positive) > 0 and max(positive) / min(positive) > 30:
                ax.set_yscale("log")
            ax.set_xlabel(axis.get("label") or axis["name"])
            ax.set_ylabel(metric_label(metric))
            if geometric:
                ax.set_xscale("log", base=2)
            ax.set_xticks(xs, [_tick(v) for v in values], rotation=0 if numeric else 20,
                          ha="center" if numeric else "right")
            ax.minorticks_off() if geometric else None
            ax.grid(alpha=0.3)
            if others:
                ax.set_title(", ".join(f"{o.get('label') or o['name']} = {_tick(v)}" for o, v in zip(others, combo)),
                             fontsize=9)
    fig.suptitle(f"{meta.get('title') or meta.get('name')}: {study.get('title') or study['name']}\n"
                 f"mean ± 95 % CI over {len(seeds)} seed{'s' if len(seeds) != 1 else ''}", fontsize=11)
    if handles:
        fig.legend(list(handles.values()), [_policy_label(p) for p in handles], loc="outside lower center",
                   ncol=min(len(handles), 6), frameon=False, fontsize=9)
    files = _save(fig, out / sweep_figure_name(meta, study, axis))
    plt.close(fig)
    return files


def sweep_figure_name(meta: dict, study: dict, axis: dict) -> str:
    """File name (PNG; the PDF beside it) of the figure of ``axis`` in ``study`` of a sweep."""
    return f"{_slug(str(meta.get('name') or 'sweep'))}_{_slug(study['name'])}_{_slug(axis['name'])}.png"


def expected_sweep_figures(meta: dict) -> list[str]:
    """Every PNG name :func:`plot_sweep` writes for a sweep whose every study has results."""
    return [sweep_figure_name(meta, s, a) for s in meta["studies"] for a in s["axes"]]


def _tick(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _policy_label(policy: str) -> str:
    return "ckpt:" + Path(policy[5:]).stem if policy.startswith("ckpt:") else policy


# --------------------------------------------------------------------------------------------- training
X_ALIASES = ("step", "env_step", "steps", "global_step", "frames", "iteration", "update")
CURVE_ALIASES = {
    "reward": ("reward", "reward_mean", "episode_reward", "return", "cav_reward"),
    "ttc": ("ttc", "ttc_mean_s", "ttc_s", "mean_ttc_s"),
    "cr": ("cr", "cr_ratio"),
    "crb": ("crb", "crb_mean", "crb_sum"),
    "crb_theta": ("crb_theta", "crb_theta_mean_rad2"),
    "crb_d": ("crb_d", "crb_d_mean_m2"),
    "kl": ("kl", "kl_bits", "kl_divergence", "voi_bits", "voi_selected_mean_bits"),
    "spacing_error": ("spacing_error", "spacing_error_m", "spacing_error_mean_m"),
    "velocity_error": ("velocity_error", "velocity_error_mps", "velocity_error_mean_mps"),
    "accel": ("accel", "accel_mps2", "acceleration", "acceleration_mps2"),
    "input_accel": ("input_accel", "input_accel_mps2", "u", "u_mps2"),
}
CURVE_LABELS = {"reward": "reward", "ttc": "mean TTC [s]", "cr": "CR ratio", "crb": "CRB",
                "crb_theta": "CRB of θ [rad²]", "crb_d": "CRB of d [m²]", "kl": "KL divergence [bit]",
                "spacing_error": "spacing error [m]",
                "velocity_error": "velocity error [m/s]", "accel": "acceleration [m/s²]",
                "input_accel": "input acceleration u [m/s²]"}
TRAINING_FIGURES = {
    "fig1_convergence": ("Convergence of TTC, CRB and CR (paper Fig. 1)", ("ttc", "crb", "crb_theta", "crb_d", "cr")),
    "fig3ef_kl_spacing": ("KL divergence and spacing error over training (paper Fig. 3e–f)", ("kl", "spacing_error")),
    "fig4_control": ("Velocity error, acceleration and input acceleration (paper Fig. 4)",
                     ("velocity_error", "accel", "input_accel")),
    "training_reward": ("Training reward", ("reward",)),
}
GROUP_COLUMNS = ("policy", "label", "run")


def _canonical(name: str) -> str:
    n = name.strip().lower()
    for prefix in ("train/", "eval/", "train.", "eval."):
        n = n.removeprefix(prefix)
    return n


def _number(text: Any) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def read_curves(folder: Path) -> list[dict]:
    """Learning curves of a training folder: [{label, x_name, x (n,), series: {canonical: (n,)}}]."""
    curves = []
    for f in sorted(folder.glob("*.csv")):
        if f.name == "results.csv":
            continue
        try:
            with open(f, newline="") as fh:
                rows = list(csv.DictReader(fh))
        except (OSError, UnicodeDecodeError, csv.Error):
            continue
        if not rows:
            continue
        cols = {_canonical(c): c for c in rows[0] if c is not None}
        group = next((cols[g] for g in GROUP_COLUMNS if g in cols), None)
        groups = dict.fromkeys(r.get(group) for r in rows) if group else {None: None}
        for g in groups:
            grows = [r for r in rows if group is None or r.get(group) == g]
            x_key = next((cols[a] for a in X_ALIASES if a in cols), None) or cols.get("episode")
            x_name = _canonical(x_key) if x_key else "row"
            x = np.array([_number(r[x_key]) for r in grows]) if x_key else np.arange(len(grows), dtype=float)
            series = {}
            for canon, aliases in CURVE_ALIASES.items():
                key = next((cols[a] for a in aliases if a in cols), None)
                if key is not None:
                    y = np.array([_number(r.get(key)) for r in grows])
                    if np.isfinite(y).any():
                        series[canon] = y
            if series:
                curves.append({"label": str(g) if g is not None else f.stem, "x_name": x_name, "x": x,
                               "series": series})
    return curves


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over the finite values (NaN where a window holds none)."""
    finite = np.isfinite(y)
    v = np.where(finite, y, 0.0)
    c = np.concatenate([[0.0], np.cumsum(v)])
    n = np.concatenate([[0], np.cumsum(finite)])
    idx = np.arange(1, len(y) + 1)
    lo = np.maximum(idx - window, 0)
    cnt = n[idx] - n[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, (c[idx] - c[lo]) / np.maximum(cnt, 1), np.nan)


def plot_training(folder: str | Path, out: str | Path) -> tuple[list[Path], list[str]]:
    """The convergence figures of a training folder; returns (files written, figures not drawn for lack of data)."""
    folder, out = Path(folder), Path(out)
    curves = read_curves(folder)
    if not curves:
        raise UserError(f"{folder}: no learning-curve CSV with any of the columns "
                        f"{', '.join(CURVE_ALIASES)} (see isac_cosim/experiments/figures.py)")
    plt = _plt()
    colors = plt.get_cmap("tab10").colors
    files: list[Path] = []
    missing: list[str] = []
    for name, (title, wanted) in TRAINING_FIGURES.items():
        cols = [c for c in wanted if any(c in cv["series"] for cv in curves)]
        if not cols:
            missing.append(name)
            continue
        fig, axs = plt.subplots(1, len(cols), figsize=(4.6 * len(cols), 3.7), squeeze=False, constrained_layout=True)
        for ax, col in zip(axs[0], cols):
            for k, cv in enumerate(curves):
                if col not in cv["series"]:
                    continue
                y = cv["series"][col]
                x = cv["x"]
                color = colors[k % len(colors)]
                window = max(1, len(y) // 25)
                if window > 1:
                    ax.plot(x, y, color=color, lw=0.6, alpha=0.3)
                    ax.plot(x, _smooth(y, window), color=color, lw=1.6, label=cv["label"])
                else:
                    ax.plot(x, y, color=color, lw=1.4, marker="o", ms=3, label=cv["label"])
            ax.set_xlabel({"step": "training step", "episode": "episode", "row": "log row"}.get(
                curves[0]["x_name"], curves[0]["x_name"].replace("_", " ")))
            ax.set_ylabel(CURVE_LABELS[col])
            ax.grid(alpha=0.3)
            if col.startswith("crb") and all(np.nanmin(c["series"][col]) > 0 for c in curves if col in c["series"]):
                ax.set_yscale("log")
        legend: dict = {}
        for ax in axs[0]:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                legend.setdefault(lab, h)
        if legend:
            fig.legend(list(legend.values()), list(legend), loc="outside lower center", ncol=min(len(legend), 5),
                       frameon=False, fontsize=9)
        fig.suptitle(f"{title}; thin: raw, thick: moving average" if any(len(c["x"]) >= 50 for c in curves)
                     else title, fontsize=11)
        files += _save(fig, out / f"{name}.png")
        plt.close(fig)
    return files, missing
