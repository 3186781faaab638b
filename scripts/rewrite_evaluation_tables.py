"""Rewrite the tables and figures of finished evaluations from the per-seed runs in their ``results.json``.

For the committed evaluations (``docs/eval/high18``, ``docs/eval/high19``, ``checkpoints/urban_4lane/validation``),
whose run folders are not kept, after the statistics code changed (e.g. the delta-method interval of a relative
change, ``experiments/stats.py::ratio_ci95``). Nothing is run: the means, CIs and paired differences are recomputed.

    python scripts/rewrite_evaluation_tables.py DIR [DIR ...] [--no-figures]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dirs", nargs="+", type=Path, help="evaluation folders holding a results.json")
    ap.add_argument("--no-figures", action="store_true", help="rewrite results.{csv,json,md} only")
    args = ap.parse_args(argv)
    from isac_cosim.experiments.evaluate import rewrite_tables

    for folder in args.dirs:
        if not (folder / "results.json").is_file():
            print(f"{folder}: no results.json (expected a finished evaluation folder)", file=sys.stderr)
            return 2
        try:
            rewrite_tables(folder, figures=not args.no_figures)
        except (ValueError, KeyError, TypeError) as exc:  # json.JSONDecodeError is a ValueError
            print(f"{folder}/results.json: not the results of an evaluation ({type(exc).__name__}: {exc})",
                  file=sys.stderr)
            return 2
        print(f"rewrote {folder}/results.*")
    return 0


if __name__ == "__main__":
    sys.exit(main())
