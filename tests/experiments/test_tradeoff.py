"""The equal-budget trade-off table and figure (experiments/tradeoff.py) on hand-made sweep rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.experiments.tradeoff import AXIS, plot_tradeoff, reports_per_cav_s, tradeoff_cells, tradeoff_markdown


def row(policy: str, budget, seed: int, cr: float, delivered: float, **kw) -> dict:
    return {"status": "ok", "policy": policy, AXIS: budget, "seed": seed, "cr_ratio": cr, "ttc_p05_s": 8.0 + seed,
            "hdv_estimates_delivered": delivered, "cavs_mean": 10.0, "sim_seconds": 20.0,
            "point_id": f"{policy}-{budget}-{seed}", **kw}


def test_reports_per_cav_second_is_delivered_over_cav_seconds():
    assert reports_per_cav_s(row("x", 1, 0, 0.0, 400.0)) == 2.0
    assert math.isnan(reports_per_cav_s({"hdv_estimates_delivered": 1.0}))
    assert math.isnan(reports_per_cav_s(dict(row("x", 1, 0, 0.0, 1.0), cavs_mean=0.0)))


def test_cells_pair_on_the_seed_within_a_budget_and_against_none():
    rows = [row("random", b, s, cr=0.002 + 0.001 * s, delivered=200.0 * b) for b in (1, 2) for s in range(3)]
    rows += [row("voi", b, s, cr=0.001 + 0.001 * s, delivered=100.0 * b) for b in (1, 2) for s in range(3)]
    rows.append(dict(row("voi", 1, 9, 0.0, 0.0), status="failed"))
    refs = [row("none", "auto", s, cr=0.004 + 0.001 * s, delivered=0.0) for s in range(3)]
    refs += [row("genie", "auto", s, cr=0.001 * s, delivered=0.0) for s in range(3)]
    cells = tradeoff_cells(rows, refs)
    assert [(c.policy, c.budget) for c in cells] == [("random", 1), ("random", 2), ("voi", 1), ("voi", 2),
                                                     ("none", "—"), ("genie", "—")]
    voi1 = cells[2]
    assert voi1.cr.n == 3, "the failed point is left out"
    assert voi1.reports.mean == pytest.approx(0.5) and voi1.reports.ci == pytest.approx(0.0)
    # paired: voi − random = −0.001 on every seed; mean(random) = 0.003 → −1/3. The difference is exact, but the
    # benchmark's mean is not (0.002, 0.003, 0.004): the delta method's half-width is t(2)·sd(d − R·y)/(√3·ȳ)
    assert voi1.vs_random.n == 3 and voi1.vs_random.mean == pytest.approx(-1 / 3)
    half = 4.302653 * np.std([-0.001 + y / 3 for y in (0.002, 0.003, 0.004)], ddof=1) / math.sqrt(3) / 0.003
    assert (voi1.vs_random.ci_high - voi1.vs_random.ci_low) / 2 == pytest.approx(half, rel=1e-6)
    # against none (paired on the seed, none does not depend on the budget): −0.003 / 0.005
    assert voi1.vs_none.n == 3 and voi1.vs_none.mean == pytest.approx(-0.6)
    assert cells[0].vs_random is None
    assert cells[5].vs_none.mean == pytest.approx((0.001 - 0.005) / 0.005)
    table = tradeoff_markdown(cells)
    assert table.count("\n") == 2 + len(cells)
    assert voi1.ttc_p05_vs_random_s.mean == 0.0 and voi1.ttc_p05_vs_random_s.n == 3, "same p5 TTC on each seed"
    assert "| `voi` | 1 | 3 | 0.5 ± 0.0 | 20.0 ± 24.8 | 9.00 ± 2.48 | -33 % ± 28 | +0.00 ± 0.00 | -60 % ± 30 |" in table


def test_a_proportional_change_has_a_sharp_relative_interval():
    """voi's CR is 2/3 of random's on every seed: the relative change is −1/3 exactly, whatever the seeds' spread."""
    rows = [row("random", 1, s, cr=0.003 * (s + 1), delivered=100.0) for s in range(4)]
    rows += [row("voi", 1, s, cr=0.002 * (s + 1), delivered=100.0) for s in range(4)]
    change = tradeoff_cells(rows)[1].vs_random
    assert change.mean == pytest.approx(-1 / 3) and change.ci_high - change.ci_low == pytest.approx(0.0, abs=1e-12)


def test_the_figure_is_written_as_png_and_pdf(tmp_path):
    rows = [row(p, b, s, cr=0.001 * (s + 1), delivered=100.0 * (8 if b == "auto" else b)) for p in ("random", "voi")
            for b in (1, 2, "auto") for s in range(2)]
    files = plot_tradeoff(tradeoff_cells(rows, [row("none", "auto", s, 0.003, 0.0) for s in range(2)]),
                          tmp_path / "f.png")
    assert [f.suffix for f in files] == [".png", ".pdf"] and all(f.stat().st_size > 1000 for f in files)
