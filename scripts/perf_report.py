"""The co-simulation's cost against the number of vehicles, RSUs and resource units: docs/performance.md.

Measures with ``scripts/bench_cosim.py``'s own timers (``bare_loop``, ``cosim``: no recording, the ``voi``
heuristic, urban_4lane with paper.yaml) and writes a page with tables and figures:

* vehicles V ≈ 100, 300 and 1000 (``demand_v100``, ``demand_high``, ``demand_v1000``), each beside the bare libsumo
  loop (SUMO step + snapshot, no control) on the same demand;
* RSUs R = 1, 2, 4, 8 at V ≈ 300 (explicit layouts spread along the 1 km arterial; 4 is ``rsus.add.xml``'s);
* resource units K = 16, 32, 64, 128, 256 at V ≈ 300 (N = 1024 tones).

Every number is a median over ``--repeats`` rounds; a round runs every setting once in turn, each co-simulation run
right after a bare loop on the same demand, and the ratio to the bare loop is taken within that pair, so this shared
VM's changing load affects both sides of a ratio alike. Cost is wall milliseconds per simulated second (1000 = real
time).

    python scripts/perf_report.py [--quick] [--repeats N] [--duration S] [--json OUT] [--out docs/performance.md]
"""

from __future__ import annotations

import datetime as _dt
import os
import statistics
import sys
import time
from pathlib import Path

from isac_cosim.experiments.reproduce import git_commit
from isac_cosim.testing import bench
from isac_cosim.threads import pin_threads

pin_threads()

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_cosim  # noqa: E402  (the measurement functions: one implementation of the timing)

WARMUP_S = {100: 120.0, 300: 120.0, 1000: 300.0}
COMPONENT_ORDER = ("traffic", "perception", "radio", "voi", "safety", "policy", "observers", "other")


def rsu_layout(n: int) -> str:
    """``traffic.rsus`` override: n RSUs evenly along the arterial, alternating kerbs (n = 4: rsus.add.xml's)."""
    items = [f"{{x_m: {round((i + 0.5) * 1000.0 / n, 1)}, y_m: {20 if i % 2 == 0 else -20}, axis_deg: 0, "
             f"height_m: 15}}" for i in range(n)]
    return "traffic.rsus=[" + ", ".join(items) + "]"


def settings(quick: bool, groups: tuple[str, ...] = ("vehicles", "rsus", "resource_units")) -> list[dict]:
    """The settings of the page's tables, in ``groups`` (a subset of :data:`GROUPS`' keys)."""
    vehicles = (100, 300) if quick else (100, 300, 1000)
    rsus = (1, 4) if quick else (1, 2, 4, 8)
    rus = (16, 64) if quick else (16, 32, 64, 128, 256)
    out = [{"group": "vehicles", "value": v, "V": v, "overrides": ()} for v in vehicles]
    out += [{"group": "rsus", "value": r, "V": 300, "overrides": ("traffic.rsu_mode=yaml", rsu_layout(r))}
            for r in rsus]
    out += [{"group": "resource_units", "value": k, "V": 300, "overrides": (f"radio.n_resource_units={k}",)}
            for k in rus]
    return [c for c in out if c["group"] in groups]


def measure(quick: bool, repeats: int, duration_s: float,
            groups: tuple[str, ...] = ("vehicles", "rsus", "resource_units")) -> dict:
    cases = settings(quick, groups)
    warm = (lambda v: 20.0) if quick else (lambda v: WARMUP_S[v])
    runs = {i: bench_cosim._setup(bench_cosim.DEMANDS[c["V"]][0], warm(c["V"]), duration_s, overrides=c["overrides"])
            for i, c in enumerate(cases)}
    demands = sorted({c["V"] for c in cases})
    bare_runs = {v: bench_cosim._setup(bench_cosim.DEMANDS[v][0], warm(v), duration_s) for v in demands}
    rounds = []
    for r in range(repeats):
        t0 = time.perf_counter()
        bare, co = {}, {}
        for i, c in enumerate(cases):
            bare[i] = bench_cosim.bare_loop(bare_runs[c["V"]], duration_s)[0]
            co[i] = bench_cosim.cosim(runs[i], duration_s)
        rounds.append({"bare_wall_s": bare, "cosim": co, "load_before": os.getloadavg()[0]})
        print(f"round {r + 1}/{repeats}: {time.perf_counter() - t0:.0f} s", flush=True)
    rows = []
    for i, c in enumerate(cases):
        walls = [rd["cosim"][i]["wall_s"] for rd in rounds]
        ratios = [rd["cosim"][i]["wall_s"] / rd["bare_wall_s"][i] for rd in rounds]
        mid = sorted((rd["cosim"][i] for rd in rounds), key=lambda x: x["wall_s"])[len(rounds) // 2]
        rows.append({"group": c["group"], "value": c["value"], "V_target": c["V"], "vehicles_mean": mid["vehicles"],
                     "rsus": len(runs[i].rsus), "n_resource_units": runs[i].config.radio.n_resource_units,
                     "cosim_ms_per_sim_s": statistics.median(walls) / duration_s * 1e3,
                     "bare_ms_per_sim_s": statistics.median(rd["bare_wall_s"][i] for rd in rounds) / duration_s * 1e3,
                     "ratio_to_bare": statistics.median(ratios), "ratio_rounds": ratios,
                     "components_ms": mid["components_ms"]})
    return {"duration_s": duration_s, "repeats": repeats, "quick": quick, "policy": "voi",
            "load_before_rounds": [rd["load_before"] for rd in rounds], "rows": rows}


GROUPS = {"vehicles": ("vehicles in the network V (mean over the run)", "vehicles_mean"),
          "rsus": ("RSUs R (V ≈ 300)", "value"),
          "resource_units": ("resource units K (V ≈ 300)", "value")}


def figures(result: dict, fig_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for group, (label, xkey) in GROUPS.items():
        rows = [r for r in result["rows"] if r["group"] == group]
        if not rows:
            continue
        fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
        xs = [r[xkey] for r in rows]
        ax.plot(xs, [r["cosim_ms_per_sim_s"] for r in rows], "o-", label="co-simulation (voi, no recording)")
        ax.plot(xs, [r["bare_ms_per_sim_s"] for r in rows], "s--", color="gray", label="bare libsumo loop")
        ax.axhline(1000, color="black", lw=0.8, ls=":", label="real time")
        ax.set_xlabel(label)
        ax.set_ylabel("wall ms per simulated second")
        if group == "vehicles" and len(xs) > 2:
            ax.set_xscale("log")
            ax.minorticks_off()
        ax.set_xticks(xs, [f"{x:.0f}" for x in xs])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        bottom = [0.0] * len(rows)
        for comp in COMPONENT_ORDER:
            vals = [max(r["components_ms"].get(comp, 0.0), 0.0) for r in rows]
            if not any(vals):
                continue
            bx.bar(range(len(rows)), vals, bottom=bottom, label=comp)
            bottom = [b + v for b, v in zip(bottom, vals)]
        bx.set_xticks(range(len(rows)), [f"{x:.0f}" for x in xs])
        bx.set_xlabel(label)
        bx.set_ylabel("ms per simulated second, by component")
        bx.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        bx.grid(axis="y", alpha=0.3)
        fig.suptitle(f"urban_4lane, co-simulation cost against {label.split(' (')[0]} "
                     f"(median of {result['repeats']})")
        path = fig_dir / f"perf_{group}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        files.append(path)
    return files


def write_page(result: dict, page: Path, fig_files: list[Path]) -> None:
    rel = os.path.relpath(fig_files[0].parent, page.parent) if fig_files else "."
    comps = [c for c in COMPONENT_ORDER if any(c in r["components_ms"] for r in result["rows"])]
    lines = ["# Performance: the co-simulation's cost against vehicles, RSUs and resource units", "",
             f"Produced by `scripts/perf_report.py{' --quick' if result['quick'] else ''}` on "
             f"{_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} at commit {git_commit(REPO)}, "
             f"{os.cpu_count()} cores; load average before each round: "
             + ", ".join(f"{v:.2f}" for v in result["load_before_rounds"]) + ".", ""]
    if result["quick"]:
        lines += ["**Quick mode (smoke test): 20 s warm-up, a few settings, one round. The numbers mean nothing.**", ""]
    lines += [f"urban_4lane with `paper.yaml` (M = 32, T = 10, Δ = 0.1 s), the `voi` heuristic, no recording, "
              f"{result['duration_s']:g} s simulated per run after the warm-up that fills the network; median of "
              f"{result['repeats']} rounds (each round runs every setting once, each right after a bare loop on the "
              "same demand). "
              "*Cost*: wall milliseconds per simulated second (1000 = real time). *Bare libsumo loop*: "
              "`simulationStep` plus the snapshot, no control, on the same demand, seed and SUMO options. "
              "*co-sim / bare*: the median of the per-pair ratios (a bare loop run right before each co-simulation "
              "run), which this shared VM's changing load biases less than the ratio of the two medians. "
              "Per-component times come from the co-simulation's own timers "
              "(`sim.timers`).", ""]
    head = ["setting", "vehicles", "RSUs", "K", "co-simulation [ms/s]", "bare libsumo [ms/s]", "co-sim / bare",
            "real-time factor"] + [f"{c} [ms/s]" for c in comps]
    for group, (label, _) in GROUPS.items():
        rows = [r for r in result["rows"] if r["group"] == group]
        if not rows:
            continue
        lines += [f"## Against {label}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in rows:
            cells = [f"{group} = {r['value']}", f"{r['vehicles_mean']:.0f}", f"{r['rsus']}", f"{r['n_resource_units']}",
                     f"{r['cosim_ms_per_sim_s']:.0f}", f"{r['bare_ms_per_sim_s']:.0f}", f"{r['ratio_to_bare']:.2f}",
                     f"{1000 / r['cosim_ms_per_sim_s']:.2f}"]
            cells += [f"{r['components_ms'].get(c, 0.0):.0f}" for c in comps]
            lines.append("| " + " | ".join(cells) + " |")
        fig = next((f for f in fig_files if f.stem == f"perf_{group}"), None)
        if fig is not None:
            lines += ["", f"![{fig.stem}]({rel}/{fig.name})"]
        lines.append("")
    measured = {r["group"] for r in result["rows"]}
    missing = [g for g in GROUPS if g not in measured]
    if missing:
        lines += ["Not measured in this run (`--groups`): the tables against "
                  + " and ".join(GROUPS[g][0] for g in missing) + "; the last ones measured are in this page's git "
                  "history.", ""]
    lines += (["The bare loop does not depend on RSUs or K (SUMO knows neither): in those tables it is the same "
               "V ≈ 300 loop measured again beside each setting. "] if {"rsus", "resource_units"} & measured else [""])
    lines[-1] += (f"Reproduce with `python scripts/perf_report.py` (about {len(result['rows'])} co-simulation runs per "
                  "round); the raw numbers go to `--json`.")
    lines.append("")
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = bench.parser(__doc__, "2 s runs, a few settings, one round (CI smoke)")
    bench.add_repeats(ap, "rounds (default 3)")
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds per run (default 30)")
    bench.add_json(ap, "write the raw results here")
    ap.add_argument("--out", default=str(REPO / "docs" / "performance.md"),
                    help="the page (default docs/performance.md)")
    ap.add_argument("--figures", help="figure folder (default: figures/performance beside the page)")
    ap.add_argument("--groups", default=",".join(GROUPS), metavar="G,...",
                    help=f"tables to measure, a subset of {','.join(GROUPS)} (default: all)")
    args = ap.parse_args(argv)
    groups = tuple(g.strip() for g in args.groups.split(",") if g.strip())
    unknown = [g for g in groups if g not in GROUPS]
    if unknown or not groups:
        ap.error(f"--groups: unknown table {unknown[0] if unknown else '(none given)'!r}; expected a subset of "
                 f"{','.join(GROUPS)}")
    import torch

    torch.set_num_threads(1)
    repeats, duration = (1, 2.0) if args.quick else (args.repeats, args.duration)
    result = measure(args.quick, repeats, duration, groups)
    page = Path(args.out)
    fig_dir = Path(args.figures) if args.figures else page.parent / "figures" / "performance"
    files = figures(result, fig_dir)
    write_page(result, page, files)
    bench.write_json(args.json, result)
    for r in result["rows"]:
        print(f"{r['group']:>15s} {r['value']:>5}: V {r['vehicles_mean']:6.0f}, co-sim {r['cosim_ms_per_sim_s']:7.0f} "
              f"ms/s, bare {r['bare_ms_per_sim_s']:5.0f} ms/s, ratio {r['ratio_to_bare']:5.2f}")
    print(f"page: {page}; figures: {fig_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
