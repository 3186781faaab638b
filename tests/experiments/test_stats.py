"""Confidence intervals and paired differences of ``evaluate``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.experiments.evaluate import aggregate, paired_differences
from isac_cosim.experiments.stats import mean_ci95, t975


def test_no_interval_without_degrees_of_freedom():
    assert math.isnan(t975(0))


def test_interval_half_width():
    x = [1.0, 2.0, 3.0, 4.0, 5.0]
    mean, ci, n = mean_ci95(x)
    assert (mean, n) == (3.0, 5) and ci == pytest.approx(2.7764 * np.std(x, ddof=1) / math.sqrt(5), rel=1e-4)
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


def test_the_paired_table_shows_each_policys_mean_difference_and_interval():
    from isac_cosim.experiments.evaluate import METRICS, aggregate, paired_differences, paired_table_markdown

    rng = np.random.default_rng(0)
    base = {m: 1.0 for m in METRICS}
    runs = {"none": [], "genie": []}
    for seed in range(5):
        ref = dict(base, seed=seed, cr_ratio=0.004 + 0.001 * rng.normal())
        runs["none"].append(ref)
        runs["genie"].append(dict(base, seed=seed, cr_ratio=ref["cr_ratio"] - 0.001 + 1e-4 * rng.normal()))
    paired = paired_differences(runs, "none")
    payload = {"policies": aggregate(runs), "paired_reference": "none", "paired_differences": paired}
    table = paired_table_markdown(payload)
    row = next(line for line in table.splitlines() if line.startswith("| `genie`"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    d = paired["genie"]["cr_ratio"]
    assert cells[1] == f"{d['mean'] * 1e4:+.2f} ± {d['ci95'] * 1e4:.2f}"
    ref_mean = payload["policies"]["none"]["cr_ratio"]["mean"]
    assert cells[2].startswith(f"{100 * d['mean'] / ref_mean:+.0f} %")
    assert "Reference `none`" in table and "5 seeds" in table


def test_absolute_table_gives_each_policys_mean_and_interval():
    from isac_cosim.experiments.evaluate import METRICS, absolute_table_markdown, aggregate

    runs = {"none": [dict({m: 1.0 for m in METRICS}, seed=s, cr_ratio=0.001 * (s + 1)) for s in range(4)]}
    stats = aggregate(runs)
    table = absolute_table_markdown({"policies": stats})
    row = next(line for line in table.splitlines() if line.startswith("| `none`"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    cr = stats["none"]["cr_ratio"]
    assert cells[1] == "4" and cells[2] == f"{cr['mean'] * 1e4:.2f} ± {cr['ci95'] * 1e4:.2f}"
    assert cr["mean"] == 0.0025
