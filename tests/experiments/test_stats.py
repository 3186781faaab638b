"""Confidence intervals and paired differences of ``evaluate``."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from isac_cosim.experiments.evaluate import aggregate, paired_differences
from isac_cosim.experiments.stats import mean_ci95, mean_ci95_table, ratio_ci95, t975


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


def _coverage(draw, true_ratio: float, rng, replications: int = 2000) -> tuple[float, float]:
    """Coverage of the 95 % interval of the ratio of paired means: (delta method, the interval that takes the
    reference's mean as known) over ``replications`` draws of (d, y) = draw(rng)."""
    hits = known = 0
    for _ in range(replications):
        d, y = draw(rng)
        r, half, n = ratio_ci95(d, y)
        hits += abs(r - true_ratio) <= half
        known += abs(r - true_ratio) <= t975(n - 1) * np.std(d, ddof=1) / math.sqrt(n) / abs(np.mean(y))
    return hits / replications, known / replications


@pytest.mark.parametrize("effect", ["proportional", "additive"])
def test_relative_change_interval_coverage_by_simulation(effect):
    """5 seeds of a reference y ~ N(26, 10.5) (a CR ratio of 26 ± 13 ×10⁻⁴, as in the budget table) and a policy
    40 % lower: in proportion to y plus noise, or by a constant plus noise (d independent of y). The delta method
    covers the true ratio −0.4 in 95 % ± 2 points of 2000 replications either way; taking the reference's mean as
    known undercovers when the effect is additive and overcovers when it is proportional."""
    n, mean_y, sd_y = 5, 26.0, 10.5

    def draw(rng):
        y = rng.normal(mean_y, sd_y, n)
        d = -0.4 * y + rng.normal(0.0, 4.0, n) if effect == "proportional" else rng.normal(-0.4 * mean_y, 4.0, n)
        return d, y

    delta, known = _coverage(draw, -0.4, np.random.default_rng(7))
    assert 0.93 <= delta <= 0.97
    assert known < 0.90 if effect == "additive" else known > 0.975


def test_ratio_interval_without_degrees_of_freedom_or_reference():
    assert ratio_ci95([-1.0], [2.0])[0] == -0.5 and math.isnan(ratio_ci95([-1.0], [2.0])[1])
    assert math.isnan(ratio_ci95([1.0, 2.0], [1.0, -1.0])[0]), "the reference's mean is 0"
    assert ratio_ci95([1.0, float("nan"), 3.0], [2.0, 1.0, None])[2] == 1, "only pairs with both values count"


def test_the_table_of_means_groups_rows_and_matches_the_one_sample_interval():
    frame = pd.DataFrame({"policy": ["a", "b", "a", "a", "b"], "x": [1.0, 5.0, 2.0, None, "text"],
                          "y": [1, 2, 3, 4, 5]})
    table = mean_ci95_table(frame, ["policy"], ["x", "y", "missing"])
    assert list(table.index) == [("a", "x"), ("a", "y"), ("a", "missing"), ("b", "x"), ("b", "y"), ("b", "missing")]
    assert tuple(table.loc[("a", "x")]) == mean_ci95([1.0, 2.0])
    assert tuple(table.loc[("a", "y")]) == mean_ci95([1, 3, 4]), "the same numbers as the one-sample function"
    assert table.loc[("b", "x"), "n"] == 1 and table.loc[("a", "missing"), "n"] == 0


def test_paired_differences_remove_the_common_seed_effect():
    base = [{"seed": s, "cr_ratio": 0.1 * s} for s in range(5)]
    better = [{"seed": s, "cr_ratio": 0.1 * s - 0.01} for s in range(5)]
    res = {"none": base, "voi": better}
    unpaired = aggregate(res)["voi"]["cr_ratio"]
    paired = paired_differences(res, "none")["voi"]["cr_ratio"]
    assert paired["mean"] == pytest.approx(-0.01) and paired["ci95"] == pytest.approx(0.0, abs=1e-12)
    assert unpaired["ci95"] > 0.1


def test_the_paired_table_shows_each_policys_mean_difference_and_interval():
    from isac_cosim.experiments.evaluate import (
        METRICS,
        aggregate,
        paired_differences,
        paired_table_markdown,
        relative_differences,
    )

    rng = np.random.default_rng(0)
    base = {m: 1.0 for m in METRICS}
    runs = {"none": [], "genie": []}
    for seed in range(5):
        ref = dict(base, seed=seed, cr_ratio=0.004 + 0.001 * rng.normal())
        runs["none"].append(ref)
        runs["genie"].append(dict(base, seed=seed, cr_ratio=ref["cr_ratio"] - 0.001 + 1e-4 * rng.normal()))
    paired = paired_differences(runs, "none")
    relative = relative_differences(runs, "none")
    payload = {"policies": aggregate(runs), "paired_reference": "none", "paired_differences": paired,
               "relative_differences": relative}
    table = paired_table_markdown(payload)
    row = next(line for line in table.splitlines() if line.startswith("| `genie`"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    d = paired["genie"]["cr_ratio"]
    assert cells[1] == f"{d['mean'] * 1e4:+.2f} ± {d['ci95'] * 1e4:.2f}"
    ref_mean = payload["policies"]["none"]["cr_ratio"]["mean"]
    rel = relative["genie"]["cr_ratio"]
    assert rel["mean"] == pytest.approx(d["mean"] / ref_mean), "every seed paired: mean(Δ) / mean(reference)"
    assert cells[2] == f"{100 * rel['mean']:+.0f} % ± {100 * rel['ci95']:.0f}"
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
