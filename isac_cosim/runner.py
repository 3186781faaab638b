"""One run of the co-simulation on a SUMO scenario, with its run directory (ARCHITECTURE "Contracts").

:func:`prepare` resolves everything a run needs (scenario, RSUs, roles, backend, policy) and reports the defaults
it applied; :func:`execute` runs it and writes the run directory:

* ``config.yaml``: the resolved configuration (re-running with it and the same seed gives the same metrics);
* ``manifest.json``: package version, seed, command line, SHA-256 of every input file, RSU layout;
* ``metrics.json``: the run summary (MODEL 7 metrics, radio and VoI statistics);
* ``run.mcap``: the log (``recording/``), when recording is on.

SIGTERM is turned into KeyboardInterrupt, so an interrupted run still writes its metrics (marked
``"interrupted": true``) and closes its log.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import platform
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

from isac_cosim import __version__
from isac_cosim.config import Config, dump_config, to_dict
from isac_cosim.traffic.roles import make_role_marker
from isac_cosim.traffic.rsus import RsuSite, place_rsus
from isac_cosim.traffic.scenario import Scenario, effective_lateral_resolution, load_scenario, long_slot_s


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class PreparedRun:
    """Everything resolved before the first SUMO step."""

    scenario: Scenario
    config: Config
    rsus: list[RsuSite]
    policy_name: str
    long_slot_s: float
    duration_s: float | None
    notes: list[str] = field(default_factory=list)


def prepare(sumocfg: str | Path, config: Config, route_files: Sequence[str] | None = None,
            policy: str | None = None, duration_s: float | None = None) -> PreparedRun:
    """Resolve the scenario and configuration (raises ScenarioError/ConfigError with one-line messages)."""
    scenario = load_scenario(sumocfg, route_files)
    notes: list[str] = []
    rsus, note = place_rsus(scenario, config.traffic)
    if note:
        notes.append(note)
    _, note = make_role_marker(config.traffic, config.seed, scenario.vtype_params())
    if note:
        notes.append(note)
    slot = long_slot_s(scenario, config.time.long_slot_s)
    if config.time.long_slot_s is None and scenario.step_length_s is None:
        notes.append(f"the .sumocfg sets no <step-length>: using Δ = {slot:g} s (time.long_slot_s)")
    duration = duration_s if duration_s is not None else config.time.duration_s
    if duration is None and scenario.end_s is not None:
        duration = max(scenario.end_s - scenario.begin_s - config.time.warmup_s, slot)
    return PreparedRun(scenario, config, rsus, policy or config.agents.policy, slot, duration, notes)


def make_backend(run: PreparedRun, log_file: Path | None = None, isolate: bool | None = None):
    """The libsumo backend of a prepared run (imports libsumo lazily).

    ``isolate`` runs it in a child process (``traffic/remote.py``); None = only if this process already runs a
    libsumo simulation (libsumo holds one per process).
    """
    from isac_cosim.traffic import sumo

    if isolate is None:
        isolate = sumo.simulation_active()
    if isolate:
        import functools

        from isac_cosim.traffic.remote import ProcessBackend

        return ProcessBackend(functools.partial(_backend_in_child, str(run.scenario.sumocfg),
                                                [str(p) for p in run.scenario.route_files], run.config,
                                                run.policy_name, log_file))
    cfg = run.config
    roles, _ = make_role_marker(cfg.traffic, cfg.seed, run.scenario.vtype_params())
    return sumo.SumoBackend(run.scenario, roles, seed=cfg.seed, step_length_s=run.long_slot_s,
                       lateral_resolution_m=effective_lateral_resolution(run.scenario, cfg.traffic),
                       cav_speed_mode=cfg.traffic.cav_speed_mode, collision_action=cfg.traffic.collision_action,
                       car_following=cfg.traffic.car_following, warmup_s=cfg.time.warmup_s,
                       extra_args=cfg.traffic.sumo_args, log_file=log_file)


def _backend_in_child(sumocfg: str, route_files: list[str], config: Config, policy: str, log_file: Path | None):
    return make_backend(prepare(sumocfg, config, route_files, policy), log_file, isolate=False)


def default_out_dir(run: PreparedRun) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{run.scenario.sumocfg.stem}-{run.policy_name.replace(':', '_').replace('/', '_')}" \
        f"-seed{run.config.seed}-{stamp}"


def manifest(run: PreparedRun, argv: Sequence[str]) -> dict:
    import numpy

    return {
        "package": "isac-cosim", "version": __version__, "seed": run.config.seed, "policy": run.policy_name,
        "command": list(argv), "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(), "numpy": numpy.__version__, "platform": platform.platform(),
        "scenario": str(run.scenario.sumocfg), "long_slot_s": run.long_slot_s,
        "short_slots": run.config.time.short_slots, "duration_s": run.duration_s,
        "inputs": {str(p): sha256_of(p) for p in run.scenario.input_files},
        "rsus": [{"id": s.rsu_id, "pos_m": s.pos_m.tolist(), "axis": s.axis.tolist(), "source": s.source}
                 for s in run.rsus],
        "notes": run.notes,
    }


class _SigtermAsInterrupt:
    """Turn SIGTERM into KeyboardInterrupt inside the block (main thread only)."""

    def __enter__(self):
        self._old = None
        try:
            self._old = signal.signal(signal.SIGTERM, self._raise)
        except ValueError:
            pass
        return self

    @staticmethod
    def _raise(signum, frame):  # noqa: ANN001
        raise KeyboardInterrupt(f"signal {signum}")

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
        return False


def execute(run: PreparedRun, out_dir: Path, *, argv: Sequence[str] = (), record: bool | None = None,
            on_progress: Callable[[float], None] | None = None, observers: Sequence = ()) -> dict:
    """Run the co-simulation and write the run directory. Returns the metrics (also in metrics.json)."""
    from agents.policy import make_policy

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    out_dir.mkdir(parents=True, exist_ok=True)
    dump_config(run.config, out_dir / "config.yaml")
    man = manifest(run, argv or sys.argv)
    (out_dir / "manifest.json").write_text(json.dumps(man, indent=2))
    policy = make_policy(run.policy_name, run.config)
    obs = list(observers)
    recorder = None
    if run.config.recording.enabled if record is None else record:
        from isac_cosim.recording import open_recorder

        recorder = open_recorder(out_dir, run, man)
        obs.append(recorder)
    driver_cls = _EnvDriver if getattr(policy, "env_driven", False) else _CosimDriver
    driver = driver_cls(run, policy, obs, out_dir / "sumo.log")
    t0 = time.perf_counter()
    interrupted = False
    metrics: dict = {}
    try:
        with _SigtermAsInterrupt():
            try:
                metrics = driver.run(on_progress)
            except KeyboardInterrupt:
                interrupted = True
                metrics = driver.summary()
    finally:
        driver.close()
        metrics.update(driver.extra(), wall_seconds=round(time.perf_counter() - t0, 3), interrupted=interrupted,
                       policy=run.policy_name, seed=run.config.seed)
        (out_dir / "metrics.json").write_text(json.dumps(_json_safe(metrics), indent=2))
        if recorder is not None:
            recorder.close(metrics)
    if interrupted:
        raise KeyboardInterrupt
    return metrics


class _CosimDriver:
    """A heuristic policy: :meth:`CoSimulation.run` asks it for every decision."""

    def __init__(self, run: PreparedRun, policy, observers: list, log_file: Path) -> None:  # noqa: ANN001
        from isac_cosim.cosim import CoSimulation

        self.run_spec = run
        self.backend = make_backend(run, log_file=log_file)
        self.sim = CoSimulation(self.backend, run.rsus, run.config, policy, observers)

    def run(self, on_progress: Callable[[float], None] | None) -> dict:
        self.sim.start()
        return self.sim.run(self.run_spec.duration_s, on_progress)

    def summary(self) -> dict:
        return self.sim.summary()

    def close(self) -> None:
        self.backend.close()

    def extra(self) -> dict:
        return {}


class _EnvDriver:
    """A trained policy acts on environment observations, so it runs through the environment core and sees
    exactly the observations it was trained on."""

    def __init__(self, run: PreparedRun, policy, observers: list, log_file: Path) -> None:  # noqa: ANN001
        from isac_cosim.env.core import EnvCore

        self.run_spec = run
        self.policy = policy
        self.core = EnvCore(run.scenario.sumocfg, run.config, route_files=[str(p) for p in run.scenario.route_files],
                            duration_s=run.duration_s, observers=observers)
        policy.checkpoint.check_layout(self.core.layout)

    def run(self, on_progress: Callable[[float], None] | None) -> dict:
        core = self.core
        core.reset(self.run_spec.config.seed)
        while not core.finished:
            core.step(*self.policy.act(core.cav_obs, core.rsu_obs))
            if on_progress is not None and core.t == 0:
                on_progress(core.sim.sim_seconds)
        return core.sim.summary()

    def summary(self) -> dict:
        return self.core.sim.summary() if self.core.sim is not None else {}

    def close(self) -> None:
        self.core.close()

    def extra(self) -> dict:
        return {"clipped_actions": self.core.clipped_total}


def _json_safe(d: dict) -> dict:
    import math

    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def config_summary(config: Config) -> dict:
    return to_dict(config)
