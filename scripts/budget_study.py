"""The equal-budget experiment (issue 19, MODEL 8 and 8.1) in one command: run (or resume) its two sweeps, then draw
the figure and write the table.

1. ``isac-cosim sweep sumo_scenarios/urban_4lane/sweeps/budget.yaml --out sweeps/budget --resume`` (7 orderings ×
   budgets 1, 2, 4, 8, auto × 5 seeds, high density, 60 s after a 120 s warm-up; about 45 s per point per core);
2. the same for ``budget_refs.yaml`` (``none``, ``genie``) into ``sweeps/budget_refs``, and for
   ``budget_floor.yaml`` (``voi_decision`` with DL_th = 0, so that the budget binds; its rows are labelled
   ``voi_decision (DL_th 0)``) into ``sweeps/budget_floor``;
3. :mod:`isac_cosim.experiments.tradeoff`: the CR ratio and the 5th-percentile TTC against the HDV reports delivered
   per CAV-second, one line per ordering (``docs/figures/results/budget_tradeoff.png``), and the table with the paired
   changes against ``random`` at the same budget and against ``none`` (``docs/eval/budget/table.md``).

The points' small result files (``sweeps/*/points/*.json``) are committed, so a resumed run on a fresh machine
only runs what is missing. ``--draw-only`` skips the sweeps.

    python scripts/budget_study.py [--workers N] [--draw-only] [--figure PNG] [--table MD]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SWEEPS = REPO / "sumo_scenarios" / "urban_4lane" / "sweeps"
STUDIES = (("budget.yaml", "sweeps/budget"), ("budget_refs.yaml", "sweeps/budget_refs"),
           ("budget_floor.yaml", "sweeps/budget_floor"))
FLOOR_LABEL = "voi_decision (DL_th 0)"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=2, help="points run at once (default 2)")
    ap.add_argument("--draw-only", action="store_true", help="do not run the sweeps; draw from their results")
    ap.add_argument("--figure", default="docs/figures/results/budget_tradeoff.png", help="figure (PNG; a PDF beside)")
    ap.add_argument("--table", default="docs/eval/budget/table.md", help="markdown table")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(REPO))
    from isac_cosim.errors import UserError
    from isac_cosim.experiments.results import read_results
    from isac_cosim.experiments.tradeoff import plot_tradeoff, tradeoff_cells, tradeoff_markdown

    if not args.draw_only:
        for file, out in STUDIES:
            cmd = [sys.executable, "-m", "isac_cosim.cli", "sweep", str(SWEEPS / file), "--out", str(REPO / out),
                   "--workers", str(args.workers), "--resume"]
            print("$", " ".join(cmd[2:]), flush=True)
            rc = subprocess.call(cmd, cwd=REPO)
            if rc != 0:
                print(f"budget_study: the sweep {file} exited with {rc}", file=sys.stderr)
                return rc
    try:
        rows, _ = read_results(REPO / STUDIES[0][1])
        refs: list[dict] = []
        if (REPO / STUDIES[1][1]).exists():
            refs, _ = read_results(REPO / STUDIES[1][1])
        else:
            print(f"budget_study: no {STUDIES[1][1]} yet: drawn without the references", file=sys.stderr)
        if (REPO / STUDIES[2][1]).exists():
            floor, _ = read_results(REPO / STUDIES[2][1])
            rows = list(rows) + [dict(r, policy=FLOOR_LABEL) for r in floor]
    except UserError as exc:
        print(f"budget_study: {exc}", file=sys.stderr)
        return 2
    cells = tradeoff_cells(rows, refs)
    table = tradeoff_markdown(cells)
    path = REPO / args.table  # an absolute path stays itself
    path.parent.mkdir(parents=True, exist_ok=True)
    seeds = max((c.cr.n for c in cells), default=0)
    path.write_text("<!-- written by scripts/budget_study.py; do not edit -->\n"
                    f"Request orderings at equal request budgets (urban_4lane high density, {seeds} seeds, 60 s "
                    "after a 120 s warm-up; mean ± 95 % CI; paired changes on the same seeds).\n\n" + table)
    figure = REPO / args.figure
    files = plot_tradeoff(cells, figure, title="Request orderings at equal request budgets (urban_4lane, high "
                                               f"density, {seeds} seeds)")
    print(table)
    print("wrote", path, *files)
    return 0


if __name__ == "__main__":
    sys.exit(main())
