"""Reproduce the seed paper's figures: run every sweep, draw every figure, write the results page.

Runs every paper sweep file in ``sumo_scenarios/urban_4lane/sweeps/`` (``fig*.yaml``, one per figure of the paper;
the folder's other sweeps, such as the equal-budget study ``budget.yaml``, are not the paper's) with
``isac-cosim sweep``'s machinery, draws its figures (``isac-cosim figures``), the convergence figures of a training
run if one is given (``--training DIR``), and writes a results page (default ``docs/results.md``) with the figures
and a table of the paper's claims beside what we measure: the paired relative change of the proposed policy against
each benchmark, with its 95 % CI, as measured, agreeing or not. Every expected figure file (PNG and PDF) is checked;
a missing one is an error (exit 1).

    python scripts/reproduce_paper.py [--quick] [--out DIR] [--workers N] [--backend local|ray] [--resume]
                                      [--training DIR] [--evaluation DIR ...] [--results-md PATH]
                                      [--proposed NAME] [--seeds N] [--duration S] [--warmup S]
                                      [--policies A,B,...]

``--quick`` is a smoke test of the whole chain (CI, a few minutes): two seeds, the first and last value of every
axis, the proposed policy and the two benchmarks, 10 s of warm-up and 4 s measured per point; its page goes to
``OUT/results.md`` unless ``--results-md`` is given, and its numbers mean nothing. ``--seeds``, ``--duration`` and
``--warmup`` and ``--policies`` shrink the full sweeps when the full grids would take too long (the page says so).
"""

from __future__ import annotations

import argparse
import sys

from isac_cosim.experiments import reproduce
from isac_cosim.threads import pin_threads


def main(argv: list[str] | None = None) -> int:
    """The options and the output of ``isac-cosim reproduce`` (:mod:`isac_cosim.experiments.reproduce`: the claims
    registry, the shrinking of the sweeps, the claims table and the page); the page says it was produced by this
    script."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    reproduce.add_arguments(ap)
    args = ap.parse_args(argv)
    pin_threads()
    return reproduce.run(args)


if __name__ == "__main__":
    sys.exit(main())
