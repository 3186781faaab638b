"""Summary statistics across seeds: mean and a Student-t 95 % confidence interval."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def t975(dof: int) -> float:
    """Student-t 0.975 quantile with ``dof`` degrees of freedom (the half-width factor of a two-sided 95 % CI)."""
    if dof < 1:
        return math.nan
    return float(stats.t.ppf(0.975, dof))


def mean_ci95(values) -> tuple[float, float, int]:  # noqa: ANN001
    """(mean, half-width of the 95 % CI, n) over the finite values; NaN half-width for n < 2."""
    x = np.asarray([v for v in values if v is not None], float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return math.nan, math.nan, 0
    if n == 1:
        return float(x[0]), math.nan, 1
    return float(x.mean()), float(t975(n - 1) * x.std(ddof=1) / math.sqrt(n)), n
