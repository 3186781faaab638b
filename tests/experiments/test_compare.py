"""Paired relative change of a policy against a benchmark (the results page's claims table)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.experiments.compare import relative_change, verdict


def rows_for(values):
    """values: {(policy, m, seed): ttc}."""
    return [{"study": "s", "m": m, "policy": p, "seed": seed, "status": "ok", "ttc": v, "point_id": f"{p}{m}{seed}"}
            for (p, m, seed), v in values.items()]


def test_relative_change_is_the_mean_paired_difference_over_the_benchmark_mean_with_a_delta_method_interval():
    bench = {(8, 0): 2.0, (8, 1): 4.0, (16, 0): 3.0, (16, 1): 5.0}
    prop = {(8, 0): 2.5, (8, 1): 4.6, (16, 0): 3.55, (16, 1): 5.45}
    rows = rows_for({("b", *k): v for k, v in bench.items()} | {("p", *k): v for k, v in prop.items()})
    rows.append({"study": "s", "m": 16, "policy": "p", "seed": 2, "status": "ok", "ttc": 9.0})  # no partner
    rows.append({"study": "s", "m": 8, "policy": "b", "seed": 3, "status": "failed", "ttc": None})
    change = relative_change(rows, "p", "b", "ttc", ["m"])
    d, y = np.array([0.5, 0.6, 0.55, 0.45]), np.array([2.0, 4.0, 3.0, 5.0])
    r = d.mean() / 3.5
    assert change.n == 4 and change.mean == pytest.approx(r)
    # Var(R) ≈ [Var(d̄) + R² Var(ȳ) − 2R Cov(d̄, ȳ)] / ȳ², with t(3)
    cov = np.cov(d, y, ddof=1)
    half = 3.182446305 * np.sqrt((cov[0, 0] + r**2 * cov[1, 1] - 2 * r * cov[0, 1]) / 4) / 3.5
    assert (change.ci_low, change.ci_high) == pytest.approx((r - half, r + half))
    assert change.cells == pytest.approx({(8,): 0.55 / 3.0, (16,): 0.5 / 4.0})
    assert change.cell_max == pytest.approx(0.55 / 3.0) and verdict(change, +1) == "as claimed"
    assert verdict(change, -1) == "opposite"


def test_where_filters_and_dedupes_shared_points():
    rows = rows_for({("b", 8, 0): 2.0, ("p", 8, 0): 1.0, ("b", 16, 0): 2.0, ("p", 16, 0): 3.0,
                     ("b", 8, 1): 2.0, ("p", 8, 1): 1.2})
    only8 = relative_change(rows, "p", "b", "ttc", ["m"], where={"m": 8})
    assert only8.n == 2 and only8.mean == pytest.approx(-0.45)
    assert verdict(only8, -1) == "not significant", "t(1) = 12.7: two seeds cannot exclude zero here"
    twice = rows + [{**r, "study": "other"} for r in rows]
    assert relative_change(twice, "p", "b", "ttc", ["m"]).n == 3, "a point in two studies counts once"
    assert relative_change(twice, "p", "b", "ttc", ["study", "m"], dedupe=False).n == 6


def test_no_pairs_and_a_single_pair():
    assert verdict(relative_change([], "p", "b", "ttc", ["m"]), 1) == "no data"
    one = relative_change(rows_for({("b", 8, 0): 2.0, ("p", 8, 0): 3.0}), "p", "b", "ttc", ["m"])
    assert one.mean == pytest.approx(0.5) and math.isnan(one.ci_low) and verdict(one, 1) == "not significant"
