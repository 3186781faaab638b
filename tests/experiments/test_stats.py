"""Confidence intervals and paired differences of ``evaluate``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.experiments.evaluate import aggregate, paired_differences
from isac_cosim.experiments.stats import mean_ci95, t975


def test_t_quantiles_and_interval():
    assert t975(4) == pytest.approx(2.776) and t975(1000) == 1.96
    x = [1.0, 2.0, 3.0, 4.0, 5.0]
    mean, ci, n = mean_ci95(x)
    assert (mean, n) == (3.0, 5) and ci == pytest.approx(2.776 * np.std(x, ddof=1) / math.sqrt(5))
    assert math.isnan(mean_ci95([7.0])[1]) and mean_ci95([None, float("nan")])[2] == 0


def test_interval_coverage_by_simulation():
    rng = np.random.default_rng(0)
    hits = 0
    for _ in range(2000):
        m, ci, _ = mean_ci95(rng.normal(1.0, 2.0, 5))
        hits += abs(m - 1.0) <= ci
    assert 0.93 <= hits / 2000 <= 0.97


def test_paired_differences_remove_the_common_seed_effect():
    base = [{"seed": s, "cr_ratio": 0.1 * s} for s in range(5)]
    better = [{"seed": s, "cr_ratio": 0.1 * s - 0.01} for s in range(5)]
    res = {"none": base, "voi": better}
    unpaired = aggregate(res)["voi"]["cr_ratio"]
    paired = paired_differences(res, "none")["voi"]["cr_ratio"]
    assert paired["mean"] == pytest.approx(-0.01) and paired["ci95"] == pytest.approx(0.0, abs=1e-12)
    assert unpaired["ci95"] > 0.1
