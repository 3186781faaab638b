"""Benchmark the co-simulation at paper scale against the bare libsumo loop, in the same run.

Scenario: urban_4lane at high density (about 300 vehicles), 4 RSUs, M = 32, K = 64, T = 10, the ``voi``
heuristic, 60 s of simulated time after a warm-up that fills the network. In the same process, on the same
scenario, seed and SUMO options, it times:

* the bare libsumo loop: ``simulationStep`` plus the snapshot (``SumoBackend.step``), no control;
* the co-simulation without recording, with the time per component (traffic, radio, VoI, perception, safety,
  policy) in milliseconds per simulated second;
* the co-simulation with MCAP recording (the recording overhead);
* the co-simulation at V ≈ 100, 300 and 1000 vehicles (``demand_v100``, ``demand_high``, ``demand_v1000``) to show
  how the cost grows with V, in rounds of all three (ratios to V300 taken within each round).

``--compare-policies voi,voi_decision`` instead times only the co-simulation at V ≈ 300 with each of the named
policies, in rounds (each round runs every policy in turn, the first one rotating), and reports each policy's
per-component ms per simulated second (median over the rounds) and its ratio to the first policy within each round:
the check that the decision VoI (MODEL 8.1) does not make the VoI component costlier than the paper's target. The
decision VoI is computed by the ``voi_decision`` policy (``agents/baselines.py``), so it is timed as ``policy``;
``voi_and_policy_ms`` (the sum of both components) is the figure to compare.

``--quick`` runs all of it on the tiny scenario for a few seconds (a smoke test for CI; no scaling runs).

Each timing is the median over ``--repeats`` runs; the runs with and without recording alternate in pairs and the
overhead is the median of the per-pair ratios. Goals (issue 4/5): real-time factor ≥ 4 on one core,
≤ 5× the bare loop, cost from V = 300 to 1000 growing at most linearly, recording ≤ 10 % overhead.

    python scripts/bench_cosim.py [--quick] [--json OUT] [--repeats N] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from isac_cosim.testing import bench
from isac_cosim.threads import pin_threads

pin_threads()

REPO = Path(__file__).resolve().parents[1]
SCEN = REPO / "sumo_scenarios" / "urban_4lane"
CFG = SCEN / "urban_4lane.sumocfg"
DEMANDS = {100: ("demand_v100.rou.xml", 120.0), 300: ("demand_high.rou.xml", 120.0),
           1000: ("demand_v1000.rou.xml", 300.0)}


TINY = REPO / "sumo_scenarios" / "tiny" / "tiny.sumocfg"
QUICK = (5.0, 2.0)
"""``--quick``: simulated seconds per run and warm-up on the tiny scenario (a smoke test of the script, no figures)."""


def _setup(route: str, warmup_s: float, duration_s: float, policy: str = "voi", overrides: tuple[str, ...] = (),
           quick: bool = False):
    """The prepared paper-scale run on ``route``; ``quick``: the tiny scenario instead (its own demand, the default
    configuration)."""
    from isac_cosim import runner
    from isac_cosim.config import load_config

    timing = [f"time.warmup_s={warmup_s}", f"time.duration_s={duration_s}", *overrides]
    if quick:
        return runner.prepare(TINY, load_config(None, timing), None, policy, duration_s)
    return runner.prepare(CFG, load_config(SCEN / "paper.yaml", timing), [str(SCEN / route)], policy, duration_s)


def bare_loop(run, duration_s: float) -> tuple[float, float]:
    """(wall seconds, mean vehicles) of SUMO step + snapshot for ``duration_s`` after the warm-up."""
    from isac_cosim import runner

    backend = runner.make_backend(run)
    snap = backend.start()
    n = int(round(duration_s / run.long_slot_s))
    vehicles = 0
    t0 = time.perf_counter()
    for _ in range(n):
        snap = backend.step()
        vehicles += snap.n_vehicles
    wall = time.perf_counter() - t0
    backend.close()
    return wall, vehicles / n


def cosim(run, duration_s: float, record_dir: Path | None = None) -> dict:
    """Wall seconds, per-component ms per simulated second and mean vehicles of one co-simulation run."""
    from agents.policy import make_policy
    from isac_cosim import runner
    from isac_cosim.sim.loop import CoSimulation

    backend = runner.make_backend(run)
    observers = []
    recorder = None
    if record_dir is not None:
        from isac_cosim.recording import open_recorder

        recorder = open_recorder(record_dir, run, runner.manifest(run, ["bench_cosim"]))
        observers.append(recorder)
    sim = CoSimulation(backend, run.rsus, run.config, make_policy(run.policy_name, run.config), observers,
                      run.scenario.road_map)
    sim.start()
    sim.timers.seconds.clear()
    vehicles = []
    t0 = time.perf_counter()
    metrics = sim.run(duration_s, lambda s: vehicles.append(sim.snapshot.n_vehicles))
    if recorder is not None:
        with sim.timers("observers"):
            recorder.close(metrics)  # summary, index, fsync and rename count as recording cost
    wall = time.perf_counter() - t0
    backend.close()
    comps = {k: v / duration_s * 1e3 for k, v in sim.timers.seconds.items()}
    comps["other"] = wall / duration_s * 1e3 - sum(comps.values())
    return {"wall_s": wall, "components_ms": comps, "vehicles": statistics.mean(vehicles) if vehicles else 0.0}


def _observer_share(r: dict, duration_s: float) -> float:
    """Wall time inside the observers (the recorder) relative to the rest of one run's wall time."""
    inside_s = r["components_ms"].get("observers", 0.0) * duration_s / 1e3
    return inside_s / (r["wall_s"] - inside_s)


def median_of(fn, repeats: int) -> tuple[float, list]:
    results = [fn() for _ in range(repeats)]
    walls = [r["wall_s"] if isinstance(r, dict) else r[0] for r in results]
    order = sorted(range(len(walls)), key=walls.__getitem__)
    return statistics.median(walls), [results[i] for i in order]


def main(argv: list[str] | None = None) -> int:
    ap = bench.parser(__doc__, "the tiny scenario only, 5 s runs after a 2 s warm-up, one repeat, no scaling runs (a "
                      "smoke test of the script for CI; its figures mean nothing)")
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run (default 60)")
    bench.add_repeats(ap, "runs per timing; the median is reported (default 3)")
    ap.add_argument("--no-scaling", action="store_true", help="skip the V = 100 / 1000 runs")
    bench.add_json(ap)
    ap.add_argument("--compare-policies", metavar="A,B,...", help="only time the co-simulation at V ≈ 300 with each "
                    "of these policies, in rounds, and compare their components (module docstring)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override for every run, e.g. --set radio.n_resource_units=128 (repeatable)")
    args = ap.parse_args(argv)
    overrides = tuple(args.set)
    import torch

    torch.set_num_threads(1)
    duration = QUICK[0] if args.quick else args.duration
    repeats = 1 if args.quick else args.repeats
    warm = (lambda v: QUICK[1]) if args.quick else (lambda v: DEMANDS[v][1])

    if args.compare_policies:
        return compare_policies([p.strip() for p in args.compare_policies.split(",") if p.strip()], warm(300),
                                duration, repeats, overrides, args.json, quick=args.quick)
    run = _setup(DEMANDS[300][0], warm(300), duration, overrides=overrides, quick=args.quick)
    bare_wall, _ = median_of(lambda: bare_loop(run, duration), repeats)
    # Recording on/off in interleaved pairs (alternating which goes first): the overhead is the median of the
    # per-pair ratios, which this VM's slow drifts in speed (±10 % between minutes) do not bias.
    plain_runs, rec_runs, pair_ratios = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            order = (False, True) if i % 2 == 0 else (True, False)
            pair = {}
            for rec in order:
                pair[rec] = cosim(run, duration, Path(tempfile.mkdtemp(dir=tmp)) if rec else None)
            plain_runs.append(pair[False])
            rec_runs.append(pair[True])
            pair_ratios.append(pair[True]["wall_s"] / pair[False]["wall_s"])
        rec_files = sorted(Path(tmp).rglob("*.mcap"))
        rec_mb = rec_files[0].stat().st_size / 1e6 if rec_files else float("nan")
    runs = sorted(plain_runs, key=lambda r: r["wall_s"])
    wall = statistics.median(r["wall_s"] for r in plain_runs)
    rec_wall = statistics.median(r["wall_s"] for r in rec_runs)
    med = runs[len(runs) // 2]
    result = {
        "scenario": "urban_4lane, demand_high", "policy": "voi", "duration_s": duration, "repeats": repeats,
        "vehicles_mean": med["vehicles"], "rsus": len(run.rsus), "n_antennas": run.config.radio.n_antennas,
        "n_resource_units": run.config.radio.n_resource_units, "short_slots": run.config.time.short_slots,
        "wall_s_median": wall, "realtime_factor": duration / wall, "bare_sumo_wall_s_median": bare_wall,
        "ratio_to_bare_sumo": wall / bare_wall, "components_ms": med["components_ms"],
        "recording": {"wall_s_median": rec_wall, "overhead": statistics.median(pair_ratios) - 1.0,
                      "overhead_pairs": [r - 1.0 for r in pair_ratios],
                      "in_run_share": statistics.median(_observer_share(r, duration) for r in rec_runs),
                      "file_mb": rec_mb, "mb_per_sim_minute": rec_mb * 60.0 / duration},
        "goals": {"realtime_factor_min": 4.0, "ratio_to_bare_sumo_max": 5.0, "recording_overhead_max": 0.10},
    }
    if args.quick:
        result["scenario"] = "tiny (--quick: a smoke test, not a measurement)"
    if not args.no_scaling and not args.quick:
        # V ≈ 100, 300 and 1000 in rounds (each round runs all three in turn), so that the cost ratios to V300 are
        # taken within a round, like the recording pairs; reported: the median of the per-round ratios.
        setups = {v: (run if v == 300 else _setup(DEMANDS[v][0], warm(v), duration, overrides=overrides))
                  for v in (100, 300, 1000)}
        rounds = [{v: cosim(setups[v], duration) for v in (100, 300, 1000)} for _ in range(repeats)]
        scaling = []
        for v in (100, 300, 1000):
            rs = sorted((r[v] for r in rounds), key=lambda x: x["wall_s"])
            mid = rs[len(rs) // 2]
            scaling.append({
                "V_target": v, "vehicles_mean": mid["vehicles"],
                "wall_ms_per_sim_s": statistics.median(x["wall_s"] for x in rs) / duration * 1e3,
                "components_ms": mid["components_ms"],
                "cost_ratio_to_V300": statistics.median(r[v]["wall_s"] / r[300]["wall_s"] for r in rounds),
                "vehicle_ratio_to_V300": statistics.median(r[v]["vehicles"] / r[300]["vehicles"] for r in rounds),
                "cost_ratio_rounds": [r[v]["wall_s"] / r[300]["wall_s"] for r in rounds]})
        result["scaling"] = scaling
        result["scaling_at_most_linear"] = scaling[2]["cost_ratio_to_V300"] <= scaling[2]["vehicle_ratio_to_V300"]
    _print(result)
    bench.write_json(args.json, result)
    return 0


def _voi_and_policy(r: dict) -> float:
    """The VoI and policy components of one run [ms per simulated second]: where the decision VoI of MODEL 8.1 is
    computed (in the policy) and the spacing VoI (in the co-simulation's selection)."""
    return r["components_ms"].get("voi", 0.0) + r["components_ms"].get("policy", 0.0)


def compare_policies(policies: list[str], warmup_s: float, duration: float, repeats: int,
                     overrides: tuple[str, ...], json_out: str | None, quick: bool = False) -> int:
    """The ``--compare-policies`` mode (module docstring); ``quick``: on the tiny scenario."""
    setups = {p: _setup(DEMANDS[300][0], warmup_s, duration, policy=p, overrides=overrides, quick=quick)
              for p in policies}
    rounds = []
    for i in range(repeats):
        order = policies[i % len(policies):] + policies[:i % len(policies)]
        rounds.append({p: cosim(setups[p], duration) for p in order})
        print(f"round {i + 1}/{repeats}: " + ", ".join(
            f"{p} {rounds[-1][p]['wall_s'] / duration * 1e3:.0f} ms/sim-s (voi "
            f"{rounds[-1][p]['components_ms'].get('voi', 0.0):.1f})" for p in policies), flush=True)
    scenario = "tiny (--quick)" if quick else "urban_4lane, demand_high"
    out: dict = {"scenario": scenario, "duration_s": duration, "repeats": repeats,
                 "reference": policies[0], "policies": {}}
    for p in policies:
        comps = sorted({k for r in rounds for k in r[p]["components_ms"]})
        out["policies"][p] = {
            "vehicles_mean": statistics.median(r[p]["vehicles"] for r in rounds),
            "wall_ms_per_sim_s": statistics.median(r[p]["wall_s"] for r in rounds) / duration * 1e3,
            "components_ms": {k: statistics.median(r[p]["components_ms"].get(k, 0.0) for r in rounds) for k in comps},
            "voi_and_policy_ms": statistics.median(_voi_and_policy(r[p]) for r in rounds),
            "voi_ratio_to_reference": statistics.median(
                r[p]["components_ms"].get("voi", 0.0) / max(r[policies[0]]["components_ms"].get("voi", 0.0), 1e-9)
                for r in rounds),
            "voi_and_policy_ratio_to_reference": statistics.median(
                _voi_and_policy(r[p]) / max(_voi_and_policy(r[policies[0]]), 1e-9) for r in rounds),
            "wall_ratio_to_reference": statistics.median(r[p]["wall_s"] / r[policies[0]]["wall_s"] for r in rounds)}
    for p, r in out["policies"].items():
        print(f"  {p:14s} {r['wall_ms_per_sim_s']:7.1f} ms per simulated second (× {r['wall_ratio_to_reference']:.2f}"
              f" of {policies[0]}); VoI {r['components_ms'].get('voi', 0.0):6.1f} ms (× "
              f"{r['voi_ratio_to_reference']:.2f}); VoI + policy {r['voi_and_policy_ms']:.1f} ms (× "
              f"{r['voi_and_policy_ratio_to_reference']:.2f}); "
              + ", ".join(f"{k} {v:.1f}" for k, v in r["components_ms"].items()))
    bench.write_json(json_out, out)
    return 0


def _print(r: dict) -> None:
    print(f"{r['scenario']}: {r['vehicles_mean']:.0f} vehicles, {r['rsus']} RSUs, M = {r['n_antennas']}, "
          f"K = {r['n_resource_units']}, T = {r['short_slots']}, policy voi, {r['duration_s']:.0f} s simulated, "
          f"median of {r['repeats']}")
    print(f"  co-simulation        {r['wall_s_median']:7.2f} s wall   real-time factor {r['realtime_factor']:5.2f}  "
          f"(goal ≥ 4)")
    print(f"  bare libsumo loop    {r['bare_sumo_wall_s_median']:7.2f} s wall   co-simulation / bare "
          f"{r['ratio_to_bare_sumo']:5.2f}  (goal ≤ 5)")
    rec = r["recording"]
    print(f"  with MCAP recording  {rec['wall_s_median']:7.2f} s wall   overhead {100 * rec['overhead']:5.1f} %  "
          f"(goal ≤ 10 %), {rec['mb_per_sim_minute']:.1f} MB per simulated minute")
    print("                       per pair: " + ", ".join(f"{100 * o:+.1f} %" for o in rec["overhead_pairs"])
          + f"; time inside the recorder in the same runs: {100 * rec['in_run_share']:.1f} % of the rest")
    print("  ms per simulated second: " + ", ".join(f"{k} {v:.1f}" for k, v in r["components_ms"].items()))
    for s in r.get("scaling", []):
        print(f"  V ≈ {s['vehicles_mean']:6.0f}: {s['wall_ms_per_sim_s']:7.1f} ms per simulated second "
              f"(× {s['cost_ratio_to_V300']:.2f} of V300 for × {s['vehicle_ratio_to_V300']:.2f} vehicles; rounds "
              + ", ".join(f"{c:.2f}" for c in s["cost_ratio_rounds"]) + ")")
    if "scaling_at_most_linear" in r:
        print(f"  cost grows at most linearly from V300 to V1000: {r['scaling_at_most_linear']}")


if __name__ == "__main__":
    sys.exit(main())
