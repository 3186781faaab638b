"""Relative change of one policy against another on the same sweep points (the paper's "X % better than" claims).

Rows are paired on (study, every axis value, seed): both policies ran the same configuration with the same seed
(common random numbers), so the paired difference Δ = proposed − benchmark removes the traffic variability shared by
both. Over the n pairs (:func:`paired_values`),

    relative change R = mean(Δ) / mean(benchmark),
    95 % CI           = R ∓ t₀.₉₇₅(n−1) · sd(Δ − R · benchmark) / (√n · |mean(benchmark)|),

the delta method for a ratio of paired means (:func:`~isac_cosim.experiments.stats.ratio_ci95`), which accounts for
the uncertainty of the benchmark's mean as well as the difference's. The same ratio per axis value ("cell") gives
the range over the axis, the counterpart of "up to X %" claims.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from isac_cosim.experiments.stats import ratio_ci95
from isac_cosim.experiments.tables import column, numbers, one_per_key, runs_frame, where_mask


@dataclass(frozen=True)
class RelativeChange:
    """Relative change (a fraction: +0.2 = 20 % larger) of ``metric`` for the proposed policy against a benchmark."""

    metric: str
    n: int
    mean: float
    ci_low: float
    ci_high: float
    cells: dict[Any, float] = field(default_factory=dict)
    """Relative change per cell (tuple of axis values), mean(Δ) / mean(benchmark) within the cell."""

    @property
    def cell_min(self) -> float:
        """The smallest relative change over the cells (NaN without cells)."""
        return min(self.cells.values()) if self.cells else math.nan

    @property
    def cell_max(self) -> float:
        """The largest relative change over the cells (NaN without cells)."""
        return max(self.cells.values()) if self.cells else math.nan


def paired_values(rows: pd.DataFrame | Iterable[dict], proposed: str, benchmark: str, metric: str,
                  cell_columns: Sequence[str], where: dict[str, Any] | None = None,
                  dedupe: bool = True) -> pd.DataFrame:
    """The pairs of :func:`relative_change`: one row per (``cell_columns``, seed) where both policies finished
    (status ok) a run matching ``where`` ({column: value}, :func:`~isac_cosim.experiments.tables.where_mask`) with a
    finite ``metric``, in the order of the proposed policy's rows; columns ``cell_columns``, seed, point_id (the
    proposed run's), proposed and benchmark (the metric's values).

    A policy with several rows for one key counts with its last. With ``dedupe`` a proposed run that belongs to two
    studies (same point_id) is counted once."""
    keys = list(dict.fromkeys([*cell_columns, "seed"]))
    frame = runs_frame(rows)
    frame = frame[(column(frame, "status") == "ok") & where_mask(frame, where or {})]
    frame = frame.reindex(columns=list(dict.fromkeys([*keys, "policy", "point_id", metric])))
    ours = one_per_key(frame[frame["policy"] == proposed], keys)
    theirs = one_per_key(frame[frame["policy"] == benchmark], keys)
    pairs = ours[[*keys, "point_id"]].assign(proposed=numbers(ours[metric])).merge(
        theirs[keys].assign(benchmark=numbers(theirs[metric])), on=keys, how="inner")
    pairs = pairs[pairs["proposed"].notna() & pairs["benchmark"].notna()]
    if dedupe:
        pairs = pairs[~(pairs["point_id"].notna() & pairs["point_id"].duplicated())]
    return pairs.reset_index(drop=True)


def relative_change(rows: pd.DataFrame | Iterable[dict], proposed: str, benchmark: str, metric: str,
                    cell_columns: Sequence[str], where: dict[str, Any] | None = None,
                    dedupe: bool = True) -> RelativeChange:
    """Paired relative change of ``metric`` (see the module docstring) over the pairs of :func:`paired_values`
    (rows as :func:`~isac_cosim.experiments.results.read_results` gives them, or their DataFrame); pairs are keyed on
    ``cell_columns`` + seed."""
    pairs = paired_values(rows, proposed, benchmark, metric, cell_columns, where, dedupe)
    if pairs.empty:
        return RelativeChange(metric, 0, math.nan, math.nan, math.nan)
    d = pairs["proposed"] - pairs["benchmark"]
    cells = {(): _ratio_of_means(d, pairs["benchmark"])}
    if cell_columns:
        cells = {_cell_key(key): _ratio_of_means(d[g.index], g["benchmark"])
                 for key, g in pairs.groupby(list(cell_columns), sort=False, dropna=False)}
    mean, half, n = ratio_ci95(d.to_numpy(), pairs["benchmark"].to_numpy())
    if not math.isfinite(mean):
        return RelativeChange(metric, n, math.nan, math.nan, math.nan, cells)
    return RelativeChange(metric, n, mean, mean - half, mean + half, cells)


def _ratio_of_means(d: pd.Series, y: pd.Series) -> float:
    y_mean = float(np.mean(y.to_numpy()))
    return float(np.mean(d.to_numpy())) / y_mean if y_mean != 0 else math.nan


def _cell_key(key: Any) -> tuple:
    """A group key of the cell columns as a tuple of Python values (None where missing)."""
    values = key if isinstance(key, tuple) else (key,)
    return tuple(None if pd.isna(v) else v.item() if isinstance(v, np.generic) else v for v in values)


def verdict(change: RelativeChange, claimed_sign: int) -> str:
    """'as claimed' when the CI lies on the claimed side of zero (+1: an increase, −1: a decrease), 'opposite'
    when it lies on the other side, 'not significant' when it contains zero, 'no data' without pairs."""
    if change.n == 0 or not math.isfinite(change.mean):
        return "no data"
    if not (math.isfinite(change.ci_low) and math.isfinite(change.ci_high)):
        return "not significant"
    if change.ci_low > 0:
        return "as claimed" if claimed_sign > 0 else "opposite"
    if change.ci_high < 0:
        return "as claimed" if claimed_sign < 0 else "opposite"
    return "not significant"
