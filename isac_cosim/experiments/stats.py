"""Summary statistics across seeds: mean and a Student-t 95 % confidence interval."""

from __future__ import annotations

import math

import numpy as np

# two-sided 97.5 % quantiles of Student's t for ν = 1 … 30 degrees of freedom
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
         2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t975(dof: int) -> float:
    """Student-t 0.975 quantile (exact table to ν = 30, the normal 1.96 beyond)."""
    if dof < 1:
        return math.nan
    return _T975[dof - 1] if dof <= len(_T975) else 1.96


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
