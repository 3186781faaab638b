"""Summary statistics across seeds: mean and a Student-t 95 % confidence interval, of one sample
(:func:`mean_ci95`), of each group and column of a table (:func:`mean_ci95_table`), and of a ratio of paired means
(:func:`ratio_ci95`, the relative change of a policy against a reference on the same seeds)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats

from isac_cosim.experiments.tables import numbers


def t975(dof: int) -> float:
    """Student-t 0.975 quantile with ``dof`` degrees of freedom (the half-width factor of a two-sided 95 % CI)."""
    if dof < 1:
        return math.nan
    return float(stats.t.ppf(0.975, dof))


def mean_ci95(values) -> tuple[float, float, int]:
    """(mean, half-width of the 95 % CI, n) over the finite values; NaN half-width for n < 2."""
    x = np.asarray([v for v in values if v is not None], float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return math.nan, math.nan, 0
    if n == 1:
        return float(x[0]), math.nan, 1
    return float(x.mean()), float(t975(n - 1) * x.std(ddof=1) / math.sqrt(n)), n


def mean_ci95_table(frame: pd.DataFrame, by: Sequence[str], columns: Sequence[str]) -> pd.DataFrame:
    """:func:`mean_ci95` of each column of ``columns`` in each group of ``frame`` by ``by``: one row per (group,
    column), indexed by (*by, "metric"), the groups in the order they first appear and the columns in the given
    order, with columns mean, ci95 and n.

    A value that is not a finite number is left out (:func:`~isac_cosim.experiments.tables.numbers`); a column the
    frame lacks has n = 0; a row with a missing group key is left out. The values enter in row order, so the
    numbers are those of :func:`mean_ci95` on the group's list."""
    table = frame.reindex(columns=[*by, *columns])
    table["_group"] = table.groupby(list(by), sort=False).ngroup()
    long = table.melt(id_vars=[*by, "_group"], value_vars=list(columns), var_name="metric")
    long = long[long["_group"] >= 0].sort_values("_group", kind="stable")
    long["value"] = numbers(long["value"])
    per_group = long.groupby([*by, "metric"], sort=False)["value"].apply(lambda v: mean_ci95(v.to_numpy()))
    return pd.DataFrame(per_group.tolist(), index=per_group.index, columns=["mean", "ci95", "n"])


def ratio_ci95(d, y) -> tuple[float, float, int]:
    """(R, half-width of its 95 % CI, n) of the ratio of paired means R = mean(d) / mean(y) over the n pairs where
    d_i and y_i are both finite: d_i the paired difference (policy − reference) and y_i the reference on seed i, so
    R is the relative change. NaN R for n = 0 or mean(y) = 0, NaN half-width for n < 2.

    The interval is the delta method with a Student-t quantile: linearising R around the means,

        Var(R) ≈ [Var(d̄) + R² Var(ȳ) − 2 R Cov(d̄, ȳ)] / ȳ² = Var(d − R·y) / (n ȳ²),
        half-width = t₀.₉₇₅(n − 1) · sd(d − R·y) / (√n · |ȳ|),

    with the sample (co)variances over the seeds. It accounts for the uncertainty of the denominator: the interval
    that treats ȳ as known (t₀.₉₇₅ · sd(d) / (√n |ȳ|), which this one becomes when y does not vary) is too narrow
    when the effect is additive (d independent of y) and too wide when it is proportional (d ∝ y, as for a policy
    that removes a share of the conflicts). Chosen over the bootstrap (``scipy.stats.bootstrap``, paired) because
    the evaluations have 5 to 10 seeds: a bootstrap of 5 pairs has at most 126 distinct resamples, its percentile
    interval undercovers at such n (it has no small-sample t correction) and BCa's acceleration estimate is
    unstable; the delta method is closed-form and needs no random seed. Its coverage over normal paired data with
    5 seeds is within a point or two of 95 % for proportional and additive effects alike (Monte Carlo:
    ``tests/experiments/test_stats.py``), as long as the reference mean is well away from zero (a coefficient of
    variation of ȳ up to about 0.3)."""
    d, y = np.asarray(d, float), np.asarray(y, float)
    finite = np.isfinite(d) & np.isfinite(y)
    d, y = d[finite], y[finite]
    n = int(d.size)
    if n == 0:
        return math.nan, math.nan, 0
    y_mean = float(np.mean(y))
    if y_mean == 0:
        return math.nan, math.nan, n
    r = float(d.mean()) / y_mean
    if n == 1:
        return r, math.nan, 1
    return r, float(t975(n - 1) * np.std(d - r * y, ddof=1) / math.sqrt(n) / abs(y_mean)), n
