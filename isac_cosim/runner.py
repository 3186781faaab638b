"""One run of the co-simulation on a SUMO scenario, with its run directory (ARCHITECTURE "Contracts").

:func:`prepare` resolves everything a run needs (scenario, RSUs, roles, backend, policy) into a :class:`PolicyRun`
and reports the defaults it applied; :func:`execute` runs it and writes the run directory:

* ``config.yaml``: the resolved configuration (re-running with it and the same seed gives the same metrics);
* ``manifest.json``: package version, seed, command line, SHA-256 of every input file, RSU layout;
* ``metrics.json``: the run summary (MODEL 7 metrics, radio and VoI statistics);
* ``run.mcap``: the log (``recording/``), when recording is on.

SIGTERM is turned into KeyboardInterrupt, so an interrupted run still writes its metrics (marked
``"interrupted": true``) and closes its log.
"""

from __future__ import annotations

import datetime as _dt
import json
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy

from isac_cosim import __version__
from isac_cosim.config import Config, dump_config, to_dict
from isac_cosim.files import sha256_of
from isac_cosim.jsonio import json_safe
from isac_cosim.recording import open_recorder
from isac_cosim.signals import SigtermAsInterrupt
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.sim.types import Policy, ReportsRunMetrics
from isac_cosim.threads import pin_threads
from isac_cosim.traffic import setup
from isac_cosim.traffic.setup import PreparedRun, make_backend

__all__ = ["PolicyRun", "PreparedRun", "default_out_dir", "execute", "make_backend", "manifest", "prepare"]


@dataclass(kw_only=True)
class PolicyRun(PreparedRun):
    """A prepared run and the policy that drives its CAVs (the traffic layer's :class:`PreparedRun` knows no
    policy). It is a :class:`PreparedRun`, so it goes wherever one goes (backend, recorder, environment)."""

    policy_name: str
    """A policy name or checkpoint path as ``agents.policy.make_policy`` takes it."""


def prepare(sumocfg: str | Path, config: Config, route_files: Sequence[str] | None = None, policy: str | None = None,
            duration_s: float | None = None) -> PolicyRun:
    """Resolve the scenario and configuration (:func:`isac_cosim.traffic.setup.prepare`) and the policy (None =
    ``agents.policy`` of the configuration). Raises ScenarioError/ConfigError with one-line messages."""
    run = setup.prepare(sumocfg, config, route_files, duration_s=duration_s)
    return PolicyRun(**{f.name: getattr(run, f.name) for f in fields(run)}, policy_name=policy or config.agents.policy)


def default_out_dir(run: PolicyRun) -> Path:
    """``runs/<scenario>-<policy>-seed<N>-<YYYYmmdd-HHMMSS>`` (``:`` and ``/`` of a ``ckpt:`` policy as ``_``)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{run.scenario.sumocfg.stem}-{run.policy_name.replace(':', '_').replace('/', '_')}" \
        f"-seed{run.config.seed}-{stamp}"


def manifest(run: PolicyRun, argv: Sequence[str]) -> dict:
    """The run's ``manifest.json``: package version, seed, policy, command line, start time, Python/NumPy and
    platform, scenario, slot timing, SHA-256 of every input file and the RSU sites."""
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


def execute(run: PolicyRun, out_dir: Path, *, argv: Sequence[str] = (), record: bool | None = None,
            on_progress: Callable[[float], None] | None = None, observers: Sequence = ()) -> dict:
    """Run the co-simulation and write the run directory. Returns the metrics (also in metrics.json)."""
    from agents.policy import make_policy  # agents sits above the core (ARCHITECTURE): imported when a policy is built

    pin_threads()
    out_dir.mkdir(parents=True, exist_ok=True)
    dump_config(run.config, out_dir / "config.yaml")
    man = manifest(run, argv or sys.argv)
    (out_dir / "manifest.json").write_text(json.dumps(man, indent=2))
    policy = make_policy(run.policy_name, run.config, run=run)
    obs = list(observers)
    recorder = None
    if run.config.recording.enabled if record is None else record:
        recorder = open_recorder(out_dir, run, man)
        obs.append(recorder)
    driver = _Driver(run, policy, obs, out_dir / "sumo.log")
    t0 = time.perf_counter()
    interrupted = False
    error: str | None = None
    metrics: dict = {}
    try:
        with SigtermAsInterrupt():
            try:
                metrics = driver.run(on_progress)
            except KeyboardInterrupt:
                interrupted = True
                metrics = driver.summary()
    except Exception as exc:
        error = f"{type(exc).__name__}: {exc}"
        raise
    finally:
        driver.close()
        if error is not None:  # the summary so far, marked; the log is aborted (a readable .part), not finalised
            try:
                metrics = driver.summary()
            except Exception:
                metrics = {}
            metrics["error"] = error
        metrics.update(policy_metrics(policy), wall_seconds=round(time.perf_counter() - t0, 3),
                       interrupted=interrupted or error is not None, policy=run.policy_name, seed=run.config.seed)
        (out_dir / "metrics.json").write_text(json.dumps(json_safe(metrics), indent=2))
        if recorder is not None:
            if error is None:
                recorder.close(metrics)
            else:
                recorder.abort()
    if interrupted:
        raise KeyboardInterrupt
    return metrics


class _Driver:
    """:meth:`CoSimulation.run` asks the policy for every decision (a baseline or a checkpoint's actors alike)."""

    def __init__(self, run: PreparedRun, policy: Policy, observers: list, log_file: Path) -> None:
        self.run_spec = run
        self.backend = make_backend(run, log_file=log_file)
        self.sim = CoSimulation(self.backend, run.rsus, run.config, policy, observers, run.scenario.road_map)

    def run(self, on_progress: Callable[[float], None] | None) -> dict:
        self.sim.start()
        return self.sim.run(self.run_spec.duration_s, on_progress)

    def summary(self) -> dict:
        return self.sim.summary()

    def close(self) -> None:
        self.backend.close()


def policy_metrics(policy: Policy) -> dict:
    """The policy's own entries of ``metrics.json`` (:class:`~isac_cosim.sim.types.ReportsRunMetrics`: a checkpoint's
    ``policy_base``, action settings and the residual's activity, MODEL 14.6); none for a baseline."""
    return policy.run_metrics() if isinstance(policy, ReportsRunMetrics) else {}


def config_summary(config: Config) -> dict:
    """The resolved configuration as a plain dict (what ``config.yaml`` holds)."""
    return to_dict(config)
