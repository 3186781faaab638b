"""Benchmark the VoI estimators on the windows of a paper-scale run (issue 12), in one process.

It runs the ``voi`` heuristic on urban_4lane at high density (paper.yaml: 4 RSUs, M = 32, K = 64, T = 10) and keeps
every batch of sample windows the short-term VoI tracker scores (each rescoring, every ``voi.rescore_every_s``).
On those same windows it then times

* the MODEL 8 plug-in estimator (``isac_cosim.voi.estimator.estimate_voi_batch``, what the run uses), and
* the hold-out estimator it replaced (``isac_cosim.testing.voi_holdout.estimate_voi_batch``, kept for this comparison),

in alternating rounds (median over ``--repeats``), and reports the ratio new / old (goal: ≤ 1, no slower). It also
prints the distribution of the VoI the run selected (median, p90, p99, max; goal: max below the bound and p99
within 10× the median), the bound B = ½ log₂ det(Σ̂_y + Φ)/det(Φ) of the pairs, and what the old estimator gives on
the same windows (its heavy tail is why it was replaced).

    python scripts/bench_voi.py [--quick] [--duration S] [--repeats N] [--json OUT]
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

from isac_cosim.testing import bench
from isac_cosim.threads import pin_threads

pin_threads()

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "sumo_scenarios" / "urban_4lane"


def record_windows(duration_s: float, warmup_s: float, seed: int) -> tuple[list, dict, dict]:
    """Run the co-simulation; returns (the short-term tracker's scored batches [(own_dim, cand_dim, floor, samples
    (P, F, D), bits (P,), bound (P,))], the run summary, the ms per simulated second of the loop's components)."""
    import numpy as np

    from agents.policy import make_policy
    from isac_cosim import runner
    from isac_cosim.config import load_config
    from isac_cosim.sim.loop import CoSimulation
    from isac_cosim.voi import tracker as tracker_module

    cfg = load_config(SCEN / "paper.yaml", [f"time.warmup_s={warmup_s}", f"seed={seed}"])
    run = runner.prepare(SCEN / "urban_4lane.sumocfg", cfg, None, "voi", duration_s)
    sim = CoSimulation(runner.make_backend(run), run.rsus, cfg, make_policy("voi", cfg),
                       road_map=run.scenario.road_map)
    short = sim.selection.voi_short
    batches: list = []
    original_scatter, original_plugin = tracker_module.window_scatter, tracker_module.plugin_voi
    pending: dict = {}

    def scatter(samples, valid=None, rows=None):
        pending["samples"] = np.array(samples if rows is None else np.asarray(samples)[rows])
        return original_scatter(samples, valid, rows)

    def plugin(n, scat, own_dim, cand_dim, floor, method="mi"):
        bits, stderr, bound = original_plugin(n, scat, own_dim, cand_dim, floor, method)
        if pending.get("tracker") is short:
            batches.append((own_dim, cand_dim, np.asarray(floor, float), pending["samples"], bits, bound))
        return bits, stderr, bound

    original_scores = type(short).scores

    def scores(self, keys, *, refresh=True):
        pending["tracker"] = self
        return original_scores(self, keys, refresh=refresh)

    tracker_module.window_scatter, tracker_module.plugin_voi = scatter, plugin
    type(short).scores = scores
    try:
        sim.start()
        summary = sim.run(duration_s)
    finally:
        tracker_module.window_scatter, tracker_module.plugin_voi = original_scatter, original_plugin
        type(short).scores = original_scores
        sim.backend.close()
    summary["voi_threshold_bits"] = cfg.voi.threshold_bits
    ms = {k: 1000.0 * v / max(sim.sim_seconds, 1e-9) for k, v in sim.timers.seconds.items()}
    return batches, summary, ms


def split(own_dim: int, cand_dim: int, samples):
    return (samples[:, :, own_dim + cand_dim:], samples[:, :, :own_dim],
            samples[:, :, own_dim:own_dim + cand_dim])


def time_estimators(batches: list, repeats: int) -> tuple[list[float], list[float], object]:
    """Seconds per round over every batch for (new, old), alternating; and the old estimator's estimates."""
    import numpy as np

    from isac_cosim.testing import voi_holdout as holdout
    from isac_cosim.voi import estimator

    new_s, old_s = [], []
    old_bits = []
    for r in range(repeats):
        for which in ("new", "old") if r % 2 == 0 else ("old", "new"):
            t0 = time.perf_counter()
            for own_dim, cand_dim, floor, samples, _, _ in batches:
                target, own, cand = split(own_dim, cand_dim, samples)
                if which == "new":
                    estimator.estimate_voi_batch(target, own, cand, floor=floor)
                else:
                    bits, _ = holdout.estimate_voi_batch(target, own, cand)
                    if r == 0:
                        old_bits.append(bits)
            (new_s if which == "new" else old_s).append(time.perf_counter() - t0)
    return new_s, old_s, np.concatenate(old_bits) if old_bits else np.zeros(0)


def main(argv: list[str] | None = None) -> int:
    p = bench.parser(__doc__, "5 s after a 30 s warm-up, one repeat (CI smoke)")
    p.add_argument("--duration", type=float, default=60.0, help="simulated seconds after the warm-up (default 60)")
    p.add_argument("--warmup", type=float, default=120.0, help="warm-up seconds (default 120)")
    p.add_argument("--seed", type=int, default=0)
    bench.add_repeats(p, "timing rounds per estimator; the median is reported")
    bench.add_json(p)
    args = p.parse_args(argv)
    if args.quick:
        args.duration, args.warmup, args.repeats = 5.0, 30.0, 1
    import numpy as np

    sys.path.insert(0, str(REPO))
    batches, summary, ms = record_windows(args.duration, args.warmup, args.seed)
    if not batches:
        print("no VoI windows were scored (too short a run?)", file=sys.stderr)
        return 1
    new_s, old_s, old_bits = time_estimators(batches, args.repeats)
    new_med, old_med = statistics.median(new_s), statistics.median(old_s)
    bits = np.concatenate([b[4] for b in batches])
    bound = np.concatenate([b[5] for b in batches])
    pairs = int(bits.size)
    th = float(summary.get("voi_threshold_bits", np.nan))
    dist = {k: summary.get(f"voi_selected_{k}_bits") for k in ("median", "p90", "p99", "max")}
    old_q = np.percentile(old_bits, [50, 90, 99, 100]) if old_bits.size else [np.nan] * 4
    result = {
        "duration_s": args.duration, "seed": args.seed, "batches": len(batches), "pair_estimates": pairs,
        "new_s": new_med, "old_s": old_med, "new_over_old": new_med / old_med,
        "new_us_per_pair": 1e6 * new_med / pairs, "old_us_per_pair": 1e6 * old_med / pairs,
        "selected": dist, "selected_count": summary.get("voi_selected_count"),
        "p99_over_median": (dist["p99"] / dist["median"]) if dist["median"] else None,
        "bound_bits": {"median": float(np.median(bound)), "max": float(bound.max())},
        "estimate_at_or_below_its_bound": bool(np.all(bits <= bound + 1e-9)),
        "max_selected_below_max_bound": bool(dist["max"] is not None and dist["max"] < bound.max()),
        "old_estimator_on_same_windows_bits": dict(zip(("median", "p90", "p99", "max"), map(float, old_q))),
        "voi_share_ms_per_sim_s": ms.get("voi"), "loop_ms_per_sim_s": sum(ms.values()), "threshold_bits": th,
    }
    print(f"urban_4lane high density, voi, seed {args.seed}, {args.duration:g} s: {len(batches)} rescorings, "
          f"{pairs} pair estimates")
    print(f"  plug-in (MODEL 8)   {new_med * 1e3:8.1f} ms   {result['new_us_per_pair']:6.1f} µs per pair")
    print(f"  hold-out (replaced) {old_med * 1e3:8.1f} ms   {result['old_us_per_pair']:6.1f} µs per pair")
    print(f"  new / old           {result['new_over_old']:8.3f}   (goal ≤ 1; median of {args.repeats} rounds)")
    print("  selected VoI [bit]  median {median:.3g}, p90 {p90:.3g}, p99 {p99:.3g}, max {max:.3g}".format(**dist)
          + f"   p99 / median {result['p99_over_median']:.2f} (goal ≤ 10)")
    print(f"  bound B [bit]       median {np.median(bound):.3g}, max {bound.max():.3g}; every estimate ≤ its bound: "
          f"{result['estimate_at_or_below_its_bound']}")
    print("  hold-out on the same windows [bit]  median {:.3g}, p90 {:.3g}, p99 {:.3g}, max {:.3g}".format(*old_q))
    print(f"  VoI share of the loop: {ms.get('voi', float('nan')):.1f} of {sum(ms.values()):.1f} ms per simulated s")
    bench.write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
