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
import hashlib
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Callable, Sequence

import numpy

from isac_cosim import __version__
from isac_cosim.config import Config, dump_config, to_dict
from isac_cosim.env.core import EnvCore
from isac_cosim.recording import open_recorder
from isac_cosim.signals import SigtermAsInterrupt
from isac_cosim.sim.loop import CoSimulation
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


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def default_out_dir(run: PolicyRun) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{run.scenario.sumocfg.stem}-{run.policy_name.replace(':', '_').replace('/', '_')}" \
        f"-seed{run.config.seed}-{stamp}"


def manifest(run: PolicyRun, argv: Sequence[str]) -> dict:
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

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    out_dir.mkdir(parents=True, exist_ok=True)
    dump_config(run.config, out_dir / "config.yaml")
    man = manifest(run, argv or sys.argv)
    (out_dir / "manifest.json").write_text(json.dumps(man, indent=2))
    policy = make_policy(run.policy_name, run.config)
    obs = list(observers)
    recorder = None
    if run.config.recording.enabled if record is None else record:
        recorder = open_recorder(out_dir, run, man)
        obs.append(recorder)
    driver_cls = _EnvDriver if getattr(policy, "env_driven", False) else _CosimDriver
    driver = driver_cls(run, policy, obs, out_dir / "sumo.log")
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
            except Exception:  # noqa: BLE001 - the original error is what the user must see
                metrics = {}
            metrics["error"] = error
        metrics.update(driver.extra(), wall_seconds=round(time.perf_counter() - t0, 3),
                       interrupted=interrupted or error is not None, policy=run.policy_name, seed=run.config.seed)
        (out_dir / "metrics.json").write_text(json.dumps(_json_safe(metrics), indent=2))
        if recorder is not None:
            if error is None:
                recorder.close(metrics)
            else:
                recorder.abort()
    if interrupted:
        raise KeyboardInterrupt
    return metrics


class _CosimDriver:
    """A heuristic policy: :meth:`CoSimulation.run` asks it for every decision."""

    def __init__(self, run: PreparedRun, policy, observers: list, log_file: Path) -> None:  # noqa: ANN001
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

    def extra(self) -> dict:
        return {}


class _EnvDriver:
    """A trained policy acts on environment observations, so it runs through the environment core and sees
    exactly the observations it was trained on."""

    def __init__(self, run: PreparedRun, policy, observers: list, log_file: Path) -> None:  # noqa: ANN001
        from agents.policy import make_base_policy  # agents sits above the core (ARCHITECTURE)

        self.run_spec = run
        self.policy = policy
        config = policy.checkpoint.apply_action_mode(run.config)  # the meaning it was trained with wins
        self.core = EnvCore(run.scenario.sumocfg, config, route_files=[str(p) for p in run.scenario.route_files],
                            duration_s=run.duration_s, observers=observers, base_policy=make_base_policy(config))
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
        """``policy_base`` (the baseline it rides on), the action settings and the residual's activity (MODEL
        14.6: mean |Δ|, the share of long-term decisions where the shield cut and where the emergency rule fired)."""
        agents = self.core.config.agents
        return {"policy_base": agents.base_policy, "clipped_actions": self.core.clipped_total,
                "cav_action": agents.cav_action, "residual_up_mps2": agents.residual_up_mps2,
                "residual_down_mps2": agents.residual_down_mps2, "shield": agents.shield,
                **self.core.activity.summary()}


def _json_safe(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def config_summary(config: Config) -> dict:
    return to_dict(config)
