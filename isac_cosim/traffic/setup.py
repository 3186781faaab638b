"""Resolve a SUMO scenario for one run and build its traffic backend (the setup every run, env and benchmark shares).

:func:`prepare` resolves everything a run needs before the first SUMO step (scenario and demand swap, RSUs, role
marking, Δ, duration) and lists the defaults it applied in ``PreparedRun.notes``; :func:`make_backend` starts the
libsumo backend for it, in this process or in a child process (``traffic/remote.py``). Nothing here knows radio,
RL or policies (``runner.prepare`` adds the run's policy): this is the traffic layer's entry point for the layers
above.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from isac_cosim.config import Config
from isac_cosim.traffic import sumo
from isac_cosim.traffic.demand import expected_departures, other_traffic_notes
from isac_cosim.traffic.remote import ProcessBackend
from isac_cosim.traffic.roles import make_role_marker
from isac_cosim.traffic.rsus import RsuSite, place_rsus
from isac_cosim.traffic.scenario import Scenario, effective_lateral_resolution, load_scenario, long_slot_s


@dataclass
class PreparedRun:
    """Everything resolved before the first SUMO step. ``notes``: one line per default applied, option dropped
    or vehicle class left out of the roles (printed at start-up, copied into manifest.json)."""

    scenario: Scenario
    config: Config
    rsus: list[RsuSite]
    long_slot_s: float
    duration_s: float | None
    notes: list[str] = field(default_factory=list)


def prepare(sumocfg: str | Path, config: Config, route_files: Sequence[str] | None = None, *,
            duration_s: float | None = None) -> PreparedRun:
    """Resolve the scenario and configuration (raises ScenarioError/ConfigError with one-line messages)."""
    scenario = load_scenario(sumocfg, route_files)
    notes: list[str] = list(scenario.notes)
    rsus, note = place_rsus(scenario, config.traffic)
    if note:
        notes.append(note)
    _, note = make_role_marker(config.traffic, config.seed, scenario.vtype_params())
    if note:
        notes.append(note)
    notes += other_traffic_notes(scenario.demand)
    slot = long_slot_s(scenario, config.time.long_slot_s)
    if config.time.long_slot_s is None and scenario.step_length_s is None:
        notes.append(f"the .sumocfg sets no <step-length>: using Δ = {slot:g} s (time.long_slot_s)")
    duration = duration_s if duration_s is not None else config.time.duration_s
    if duration is None and scenario.end_s is not None:
        duration = max(scenario.end_s - scenario.begin_s - config.time.warmup_s, slot)
    return PreparedRun(scenario, config, rsus, slot, duration, notes)


def make_backend(run: PreparedRun, log_file: Path | None = None, isolate: bool | None = None):
    """The libsumo backend of a prepared run (imports libsumo lazily).

    ``isolate`` runs it in a child process (``traffic/remote.py``); None = only if this process already runs a
    libsumo simulation (libsumo holds one per process).
    """
    if isolate is None:
        isolate = sumo.simulation_active()
    if isolate:
        return ProcessBackend(functools.partial(_backend_in_child, str(run.scenario.sumocfg),
                                                [str(p) for p in run.scenario.route_files], run.config,
                                                log_file))
    cfg = run.config
    roles, _ = make_role_marker(cfg.traffic, cfg.seed, run.scenario.vtype_params())
    return sumo.SumoBackend(run.scenario, roles, seed=cfg.seed, step_length_s=run.long_slot_s,
                       lateral_resolution_m=effective_lateral_resolution(run.scenario, cfg.traffic),
                       cav_speed_mode=cfg.traffic.cav_speed_mode, collision_action=cfg.traffic.collision_action,
                       car_following=cfg.traffic.car_following, warmup_s=cfg.time.warmup_s,
                       extra_args=cfg.traffic.sumo_args, log_file=log_file,
                       cav_lane_changes=cfg.control.lane_change,
                       cav_navigation=cfg.control.lane_change or cfg.control.junction_yield)


def _backend_in_child(sumocfg: str, route_files: list[str], config: Config, log_file: Path | None):
    return make_backend(prepare(sumocfg, config, route_files), log_file, isolate=False)


DEFAULT_EPISODE_S = 3600.0
"""Horizon of :func:`expected_cav_departures` for a run without a duration."""


def expected_cav_departures(run: PreparedRun) -> float:
    """Expected CAV departures from the scenario's begin to the end of the run (warm-up included), from the demand
    (``traffic/demand.py``) and the run's role marking."""
    cfg = run.config
    scenario = run.scenario
    marker, _ = make_role_marker(cfg.traffic, cfg.seed, scenario.vtype_params())
    until_s = scenario.begin_s + cfg.time.warmup_s + (run.duration_s or DEFAULT_EPISODE_S)
    return expected_departures(scenario.demand, marker, until_s, scenario.begin_s).cav
