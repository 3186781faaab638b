"""Console output of a run: header with the defaults applied, a progress bar, and the summary table (rich)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

SUMMARY_ROWS = [
    ("cr_ratio", "CR ratio (risky / all instances)", "{:.4f}"),
    ("ttc_mean_s", "mean TTC, closing instances [s] (clipped at 30 s)", "{:.2f}"),
    ("ttc_p05_s", "5th-percentile TTC [s]", "{:.2f}"),
    ("tet_s_per_veh_h", "TET [s per vehicle-hour]", "{:.1f}"),
    ("collisions", "collision events (rear-end / lateral / junction / other)", None),
    ("collisions_per_veh_h", "collisions per vehicle-hour", "{:.3f}"),
    ("cutin_conflicts", "cut-in conflicts", "{:d}"),
    ("rear_cr_ratio", "CR ratio of the CAVs' followers", "{:.4f}"),
    ("sumo_override_ratio", "SUMO override ratio (should be 0)", "{:.4f}"),
    ("view_cr_ratio", "CR ratio, CAVs' own view", "{:.4f}"),
    ("delivery_ratio", "delivery ratio (items delivered / requested)", "{:.3f}"),
    ("crb_theta_mean_rad2", "mean CRB θ of delivered HDV estimates [rad²]", "{:.3e}"),
    ("crb_d_mean_m2", "mean CRB d of delivered HDV estimates [m²]", "{:.3e}"),
    ("voi_selected_median_bits", "VoI of the selected items [bit]: median / p90 / p99 / max", None),
    ("sum_rate_mbps", "mean sum rate [Mbit/s]", "{:.1f}"),
    ("rate_outage", "rate-constraint outage", "{:.3f}"),
    ("vehicles_seen", "vehicles (CAV / HDV / other)", None),
    ("sim_seconds", "simulated seconds", "{:.1f}"),
    ("wall_seconds", "wall seconds", "{:.1f}"),
]


def format_value(key: str, value, fmt: str | None, metrics: dict) -> str:
    """The text of one summary row: ``value`` through ``fmt``; '–' for None, NaN or ±inf; vehicles as
    ``all (CAV / HDV / other)``, collisions with their classes, the selected VoI as its median / p90 / p99 / max."""
    if key == "vehicles_seen":
        return (f"{metrics.get('vehicles_seen', 0)} ({metrics.get('cavs_seen', 0)} / {metrics.get('hdvs_seen', 0)}"
                f" / {metrics.get('others_seen', 0)})")
    if key == "collisions" and value is not None:
        parts = " / ".join(str(int(metrics.get(f"collisions_{c}", 0))) for c in ("rear_end", "lateral", "junction",
                                                                                  "other"))
        return f"{int(value)} ({parts})"
    if key == "voi_selected_median_bits":
        vals = [metrics.get(f"voi_selected_{q}_bits") for q in ("median", "p90", "p99", "max")]
        if any(v is None or not math.isfinite(v) for v in vals):
            return "–"
        return " / ".join(f"{v:.3g}" for v in vals)
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    if fmt == "{:d}":
        return str(int(value))
    return fmt.format(value) if fmt else str(value)


def summary_table(metrics: dict, title: str = "run summary") -> Table:
    """The run summary as a rich table, a row per :data:`SUMMARY_ROWS` entry present in ``metrics``."""
    table = Table(title=title, show_header=True, header_style="bold")
    table.add_column("metric")
    table.add_column("value", justify="right")
    for key, label, fmt in SUMMARY_ROWS:
        if key in metrics or key == "vehicles_seen":
            table.add_row(escape(label), format_value(key, metrics.get(key), fmt, metrics))
    return table


class RunConsole:
    """Prints to stderr so that stdout stays free for machine-readable output."""

    def __init__(self, quiet: bool = False) -> None:
        self.quiet = quiet
        self.console = Console(stderr=True, soft_wrap=True)

    def header(self, run, out: Path) -> None:
        """Print the run's scenario, policy, seed, Δ, T, RSU count, run directory and the preparation's notes."""
        c = self.console
        c.print(f"[bold]isac-cosim run[/] {run.scenario.sumocfg}")
        c.print(f"  policy {run.policy_name}, seed {run.config.seed}, Δ = {run.long_slot_s:g} s, "
                f"T = {run.config.time.short_slots}, {len(run.rsus)} RSU(s), out {out}")
        for note in run.notes:
            c.print(f"  [yellow]note:[/] {note}")

    @contextmanager
    def progress(self, total_s: float | None) -> Iterator[Callable[[float], None]]:
        """A context yielding the callback that advances the progress bar to ``sim_s`` simulated seconds (of
        ``total_s``; None: unknown); redraws at most every 0.5 s simulated. A no-op callback when quiet."""
        if self.quiet:
            yield lambda _t: None
            return
        columns = [TextColumn("simulating"), BarColumn(), TextColumn("{task.completed:.1f}/{task.total:.0f} s"),
                   TimeElapsedColumn(), TimeRemainingColumn()]
        with Progress(*columns, console=self.console, transient=False) as prog:
            task = prog.add_task("sim", total=total_s)
            last = [0.0]

            def advance(sim_s: float) -> None:
                if sim_s - last[0] >= 0.5 or (total_s is not None and sim_s >= total_s):
                    prog.update(task, completed=sim_s)
                    last[0] = sim_s

            yield advance

    def summary(self, metrics: dict, out: Path) -> None:
        """Print the summary table of ``metrics`` and the run directory."""
        self.console.print(summary_table(metrics))
        self.console.print(f"run directory: {out}")

    def interrupted(self, out: Path) -> None:
        """Print that the run was interrupted and where its partial metrics and log are."""
        self.console.print(f"[yellow]interrupted[/]: partial metrics and log in {out}")
