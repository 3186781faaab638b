"""The training loop of ``isac-cosim train``: collection, two-time-scale updates, logs and checkpoints.

One *iteration* steps every worker's environment once (W environment steps; ``--steps`` counts environment
steps). Per iteration: the agents act on the observations (with exploration noise), the :class:`EnvPool` steps,
the :class:`~agents.maddpg.TransitionBuilder` turns the step into per-agent transitions of the three learners, and
every ``train.update_every`` iterations (after ``train.warmup_steps``) each short-term learner is updated
``train.short_updates`` times and the long-term learner ``train.long_updates`` times. Episodes run on all workers
together; episode e of worker w has seed ``train.episode_seed_base + e·W + w``.

Run directory (``--out``):

* ``config.yaml``, ``manifest.json`` (command, versions, input hashes, the resumes);
* ``curves.csv``, ``episodes.csv``, ``train.mcap`` (:mod:`agents.training.curves`);
* ``policy.pt``: the latest policy (``ckpt:OUT/policy.pt`` for ``run``/``evaluate``);
* ``checkpoints/step-NNNNNNNNNN/``: ``state.pt`` (networks, target networks, optimisers, normalisers, noise,
  counters, RNG state, the transitions still open, the current episode's actions), ``buffers/`` (replay buffers,
  ``train.save_buffers``) and ``policy.pt``; ``checkpoints/LATEST`` names the newest complete one (a checkpoint
  is written to a ``.tmp`` folder and renamed, so a kill never leaves a half-written one behind).

Resume. SUMO cannot be saved mid-episode, so ``--resume`` restarts the current episode with its seed and replays
the actions the checkpoint recorded for it (no network, no random draw), checks that the environment arrives at
the recorded observation, and continues with the restored RNG state: the run then goes on bit for bit as if it had
not stopped (on CPU; CUDA kernels are not all deterministic). SIGINT/SIGTERM stop at the end of the iteration,
write a checkpoint and close the logs.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import logging
import platform
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import torch
from tensordict import TensorDict

from agents.checkpoint import action_settings, save_policy
from agents.maddpg import AgentLayout, Maddpg, TransitionBuilder
from agents.policy import make_base_policy, make_request_base
from agents.training.curves import EPISODE_METRICS, REWARD_TERMS, CurveLog
from agents.training.envpool import EnvPool
from isac_cosim import __version__
from isac_cosim.config import Config, dump_config, load_config, to_dict
from isac_cosim.env.core import EnvCore, Layout
from isac_cosim.errors import UserError
from isac_cosim.files import sha256_of
from isac_cosim.signals import StopFlag
from isac_cosim.threads import pin_threads

STATE_FORMAT = "isac-cosim/train-v1"
LATEST = "LATEST"
SHORT_LEARNERS = ("rsu", "cav_req")
LONG_LEARNERS = ("cav_long",)


@dataclass(frozen=True)
class TrainSetup:
    """The resolved inputs of one ``train`` invocation."""

    scenario: Path
    config: Config
    route_files: tuple[str, ...] | None
    out_dir: Path
    steps: int
    device: str
    resume: bool
    argv: tuple[str, ...] = ()
    warm_start: Path | None = None
    """A training state (``state.pt``, or a folder holding one) to start from: networks, optimisers, normalisers,
    noise and counters, no replay buffers (a warm restart on another machine)."""


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        out.update(_flat(v, key + ".") if isinstance(v, dict) else {key: v})
    return out


def config_differences(a: Config, b: Config) -> list[tuple[str, object, object]]:
    """(dotted key, value in a, value in b) for every key where the two configurations differ."""
    fa, fb = _flat(to_dict(a)), _flat(to_dict(b))
    return [(k, fa.get(k), fb.get(k)) for k in sorted(set(fa) | set(fb)) if fa.get(k) != fb.get(k)]


def resolve(scenario: str, config_path: str | None, overrides: Sequence[str], route_files: Sequence[str] | None,
            out: str, steps: int, resume: bool, device: str, argv: Sequence[str] = (),
            warm_start: str | None = None) -> TrainSetup:
    """Check the arguments and resolve the configuration (on ``--resume``: the run's ``config.yaml``, which an
    explicit ``--config``/``--set`` must not contradict). Raises UserError/ConfigError with one-line messages."""
    if warm_start is not None:
        if resume:
            raise UserError("--warm-start and --resume: give one (--resume continues a run directory bit for bit, "
                            "--warm-start starts a new one from a training state)")
        ws = Path(warm_start)
        ws = ws / "state.pt" if ws.is_dir() else ws
        if not ws.is_file():
            raise UserError(f"--warm-start {warm_start}: no training state (state.pt) there")
    if steps <= 0:
        raise UserError(f"--steps: expected a positive number of environment steps, got {steps}")
    if device not in ("cpu", "cuda"):
        raise UserError(f"--device: expected cpu or cuda, got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise UserError(f"--device cuda: CUDA is not available to this torch ({torch.__version__})")
    out_dir = Path(out)
    given = load_config(config_path, overrides)
    if resume:
        saved = out_dir / "config.yaml"
        if not saved.is_file():
            raise UserError(f"{out_dir}: nothing to resume (no config.yaml; run without --resume first)")
        config = load_config(saved)
        if config_path is not None or overrides:
            diff = config_differences(config, given)
            if diff:
                key, was, now = diff[0]
                raise UserError(f"{saved}: the run was trained with {key} = {was!r}, this command gives {now!r}; "
                                "resume with the run's configuration (omit --config and --set)")
    else:
        config = given
        if (out_dir / "checkpoints" / LATEST).exists():
            raise UserError(f"{out_dir}: already holds a training run; use --resume to continue it or another --out")
    return TrainSetup(Path(scenario), config, tuple(route_files) if route_files else None, out_dir, int(steps),
                      device, resume, tuple(argv), ws if warm_start is not None else None)


class TrainingPool(Protocol):
    """An environment pool given to the :class:`Trainer` instead of the scenario's (tests, e.g.
    ``tests/agents/gap_toy.py``): :class:`EnvPool`'s methods, its ``layout`` and ``n``, and the short-term slot."""

    n: int
    """W, the number of environments stepped in lockstep."""
    layout: Layout
    """The sizes of the agent groups and of their vectors (``env.core.Layout``)."""
    short_slot_s: float
    """The short-term slot length [s] (the curves' time axis)."""

    def reset(self, seeds: Sequence[int]) -> TensorDict:
        """Start an episode in each environment (``seeds`` (W,)); the first batch [W] (:class:`EnvPool`)."""

    def step(self, cav_action: torch.Tensor, rsu_action: torch.Tensor, req_action: torch.Tensor | None = None
             ) -> TensorDict:
        """One short-term slot with the actions (W, N, 2), (W, R, 2·S) and, with a request learner, (W, N, C); the
        next batch [W] (:class:`EnvPool`)."""

    def summaries(self) -> list[dict]:
        """The run summary of each environment's episode, W dicts (``metrics.json`` keys)."""

    def close(self) -> None:
        """Stop the environments."""


class Trainer:
    """See the module docstring."""

    def __init__(self, setup: TrainSetup, pool: TrainingPool | None = None) -> None:
        """``pool``: an environment pool to train on instead of the scenario's (tests: any object with the
        :class:`EnvPool` methods and ``layout``, ``short_slot_s``)."""
        logging.getLogger("torchrl").setLevel(logging.WARNING)
        self.setup = setup
        cfg = self.config = setup.config
        if pool is None:
            probe = EnvCore(setup.scenario, cfg, route_files=setup.route_files,  # checks the inputs; no SUMO yet
                            base_policy=make_base_policy(cfg), request_base=make_request_base(cfg))
            self.env_layout = probe.layout
            self.input_files = list(probe.run.scenario.input_files)
            self.short_slot_s = probe.run.long_slot_s / cfg.time.short_slots
            self.n_workers = cfg.train.workers
        else:
            self.env_layout, self.input_files, self.short_slot_s = pool.layout, [], pool.short_slot_s
            self.n_workers = pool.n
        self._given_pool = pool
        self.device = torch.device(setup.device)
        torch.manual_seed(cfg.seed)
        scratch = None
        if cfg.train.buffer_storage == "memmap":
            scratch = str(setup.out_dir / "buffers")
            if setup.resume:  # the stopped session's working copy: the checkpoint holds the buffers
                shutil.rmtree(scratch, ignore_errors=True)
        self.agent_layout = AgentLayout.of(self.env_layout, cfg.agents, cfg.time.short_slots)
        self.agent = Maddpg(self.agent_layout, cfg.agents, self.device, scratch)
        self.builder = TransitionBuilder(self.agent)
        self.pool: TrainingPool | EnvPool | None = None
        self.frames = 0
        self.iteration = 0
        self.episode = 0
        self.in_episode = False
        self.active = torch.zeros(self.n_workers, dtype=torch.bool)
        self.obs: TensorDict | None = None
        self.action_log: list[tuple[torch.Tensor, ...]] = []
        """The actions sent in the current episode, per iteration (CAV, RSU(, request)): replayed on resume."""
        self._reset_window()
        self._reset_episode_stats()
        self.last_episode: dict = {}
        self.log: CurveLog | None = None
        self.last_checkpoint_frames = 0
        self.t_start = time.perf_counter()

    # ------------------------------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Write the run directory's header files (or load the checkpoint on resume) and start the workers."""
        out = self.setup.out_dir
        out.mkdir(parents=True, exist_ok=True)
        resume_step = None
        if self.setup.resume:
            resume_step = self._load_checkpoint()
        else:
            dump_config(self.config, out / "config.yaml")
            if self.setup.warm_start is not None:
                self._warm_start(self.setup.warm_start)
        self._write_manifest()
        self.log = CurveLog(out, list(self.agent.learners), self.short_slot_s, resume_step)
        self.pool = self._given_pool or EnvPool(self.setup.scenario, self.config, self.n_workers,
                                                n_cav_slots=self.env_layout.n_cav, route_files=self.setup.route_files)
        if self.in_episode:
            self._replay_episode()

    @property
    def _pool(self) -> TrainingPool | EnvPool:
        """The environment pool (started by :meth:`open`)."""
        if self.pool is None:
            raise RuntimeError("the trainer is not open: call open() first")
        return self.pool

    @property
    def _log(self) -> CurveLog:
        """The training curves' log (opened by :meth:`open`)."""
        if self.log is None:
            raise RuntimeError("the trainer is not open: call open() first")
        return self.log

    @property
    def _obs(self) -> TensorDict:
        """The current observation batch [W] (set when an episode starts)."""
        if self.obs is None:
            raise RuntimeError("no episode is running: the trainer is not open")
        return self.obs

    def close(self) -> None:
        """Stop the environment pool and close the curves' log (idempotent); a later :meth:`open` starts again."""
        if self.pool is not None:
            self.pool.close()
            self.pool = None
        if self.log is not None:
            self.log.close()
            self.log = None

    def _write_manifest(self) -> None:
        import torchrl

        path = self.setup.out_dir / "manifest.json"
        old = json.loads(path.read_text()) if self.setup.resume and path.is_file() else {}
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        man = old or {"package": "isac-cosim", "version": __version__, "kind": "train", "started_utc": now,
                      "command": list(self.setup.argv or sys.argv), "scenario": str(self.setup.scenario),
                      "inputs": {str(p): sha256_of(p) for p in self.input_files},
                      "python": platform.python_version(), "torch": torch.__version__,
                      "torchrl": torchrl.__version__, "platform": platform.platform(), "device": self.setup.device,
                      "workers": self.n_workers, "cav_action": self.config.agents.cav_action,
                      "layout": dataclasses.asdict(self.env_layout), "resumes": []}
        if self.setup.resume:
            man.setdefault("resumes", []).append({"at_step": self.frames, "utc": now,
                                                  "command": list(self.setup.argv or sys.argv)})
        if self.setup.warm_start is not None and not self.setup.resume:
            man["warm_start"] = {"from": str(self.setup.warm_start), "at_step": self.frames,
                                 "episode": self.episode}
        path.write_text(json.dumps(man, indent=2))

    # ------------------------------------------------------------------------------------------ loop
    def run(self, on_progress: Callable[[dict], None] | None = None) -> dict:
        """Train until ``setup.steps`` environment steps; returns the last progress row."""
        total = self.setup.steps
        tc = self.config.train
        row: dict = {}
        with StopFlag() as stop:
            while self.frames < total and stop.reason is None:
                self._iterate()
                if self.frames // tc.log_every > (self.frames - self.n_workers) // tc.log_every:
                    row = self._log_row()
                if self.frames // tc.checkpoint_every > self.last_checkpoint_frames // tc.checkpoint_every:
                    self.save_checkpoint()
                if on_progress is not None:
                    on_progress(self.status())
            if row.get("step") != self.frames:
                row = self._log_row()
            if self.frames != self.last_checkpoint_frames:
                self.save_checkpoint()
            if stop.reason is not None:
                row["stopped_by"] = stop.reason
        return row

    def status(self) -> dict:
        """The progress bar's fields: environment steps, episode, the window's mean CAV reward, the last episode's
        mean TTC [s] and CR ratio, and the exploration noise's std."""
        ep = self.last_episode
        n = max(self.window["cav_n"], 1)
        return {"step": self.frames, "episode": self.episode, "cav_reward": self.window["cav_sum"] / n,
                "ttc_mean_s": ep.get("ttc_mean_s"), "cr_ratio": ep.get("cr_ratio"), "noise_std": self.agent.noise_std}

    def _episode_seeds(self, episode: int) -> list[int]:
        base = self.config.train.episode_seed_base
        return [base + episode * self.n_workers + w for w in range(self.n_workers)]

    def _start_episode(self) -> None:
        self.obs = self._pool.reset(self._episode_seeds(self.episode))
        self.active = torch.ones(self.n_workers, dtype=torch.bool)
        self.in_episode = True
        self.builder.reset()
        self.agent.reset_noise()
        self.action_log = []
        self._reset_episode_stats()

    def _iterate(self) -> None:
        if not self.in_episode:
            self._start_episode()
        obs, active = self._obs, self.active
        phase_long = bool(obs["phase_long"].any())
        live = obs["cav", "mask"] & active[:, None]
        self.agent.observe(obs["cav", "observation"], live, obs["rsu", "observation"][active])
        cav_a, rsu_a = self.agent.act(obs["cav", "observation"], live, obs["rsu", "observation"], phase_long,
                                      explore=True)
        self._last_phase_long = phase_long
        acts: tuple[torch.Tensor, ...] = (cav_a, rsu_a)
        req_a = None
        if "cav_req" in self.agent.learners:
            req_a = self.agent.act_requests(obs["cav", "observation"], live, phase_long, explore=True)
            acts = (cav_a, rsu_a, req_a)
        self.action_log.append(tuple(a.clone() for a in acts))
        self.builder.begin(obs, cav_a, rsu_a, phase_long, active, req_a)
        nxt = self._pool.step(*acts)
        truncated = nxt["truncated"] & active
        for name, transitions in self.builder.end(nxt, truncated).items():
            self.agent.learners[name].add(transitions)
        self._account(nxt, live, active)
        self.active = active & ~nxt["truncated"]
        self.obs = nxt.select("cav", "rsu", "phase_long")
        self.iteration += 1
        self.frames += self.n_workers
        self.agent.step_noise()
        if not self.active.any():
            self._end_episode()
        tc = self.config.train
        if self.frames >= tc.warmup_steps and self.iteration % tc.update_every == 0:
            for k in range(max(tc.short_updates, tc.long_updates)):
                names = [n for n in SHORT_LEARNERS if k < tc.short_updates and n in self.agent.learners]
                names += [n for n in LONG_LEARNERS if k < tc.long_updates]
                self.agent.update(names)

    def _account(self, nxt: TensorDict, live: torch.Tensor, active: torch.Tensor) -> None:
        """Reward statistics: CAV rewards per long-term transition (set on the steps that close a long-term slot,
        for the slots live when it opened), with their terms; RSU rewards per agent and step."""
        closing = live & nxt["closes_long"][:, None]
        cav_r = nxt["cav", "reward"].squeeze(-1) * closing
        terms = (nxt["cav", "reward_terms"] * closing.unsqueeze(-1)).sum((0, 1))
        rsu_r = nxt["rsu", "reward"].squeeze(-1) * active[:, None]
        if self._last_phase_long:
            self.window["clip"] += int((nxt["cav", "clipped"] & live).sum())
            self.window["decisions"] += int(live.sum())
        if "request_reward" in nxt["cav"].keys():
            self.window["req_sum"] = self.window.get("req_sum", 0.0) + float(
                (nxt["cav", "request_reward"].squeeze(-1) * closing).sum())
            self.window["req_items"] = self.window.get("req_items", 0.0) + float(
                (nxt["cav", "request_items"].squeeze(-1) * closing).sum())
        for stats in (self.window, self.ep_stats):
            stats["cav_sum"] += float(cav_r.sum())
            stats["cav_n"] += int(closing.sum())
            stats["rsu_sum"] += float(rsu_r.sum())
            stats["rsu_n"] += int(active.sum()) * rsu_r.shape[1]
        for k, name in enumerate(REWARD_TERMS):
            self.window[f"r_{name}"] = self.window.get(f"r_{name}", 0.0) + float(terms[k])
        self.ep_worker["cav_sum"] += cav_r.sum(1).double()
        self.ep_worker["cav_n"] += closing.sum(1).double()
        self.ep_worker["rsu_sum"] += rsu_r.sum(1).double()
        self.ep_worker["rsu_n"] += active.double() * rsu_r.shape[1]

    def _end_episode(self) -> None:
        summaries = self._pool.summaries()
        seeds = self._episode_seeds(self.episode)
        metrics: dict[str, list] = {m: [] for m in EPISODE_METRICS}
        for w, summary in enumerate(summaries):
            ew = {k: float(v[w]) for k, v in self.ep_worker.items()}
            row = {"step": self.frames, "episode": self.episode, "worker": w, "seed": seeds[w],
                   "cav_reward": ew["cav_sum"] / ew["cav_n"] if ew["cav_n"] else None,
                   "rsu_reward": ew["rsu_sum"] / ew["rsu_n"] if ew["rsu_n"] else None}
            for m in EPISODE_METRICS:
                row[m] = summary.get(m)
                if isinstance(summary.get(m), (int, float)):
                    metrics[m].append(float(summary[m]))
            self._log.write("episode", row)
        self.last_episode = {m: (sum(v) / len(v) if v else None) for m, v in metrics.items()}
        self.episode += 1
        self.in_episode = False
        self.builder.reset()
        self.action_log = []

    def _reset_window(self) -> None:
        self.window = {"cav_sum": 0.0, "cav_n": 0, "rsu_sum": 0.0, "rsu_n": 0, "clip": 0, "decisions": 0,
                       **{f"r_{name}": 0.0 for name in REWARD_TERMS}}

    def _reset_episode_stats(self) -> None:
        self.ep_stats = {"cav_sum": 0.0, "cav_n": 0, "rsu_sum": 0.0, "rsu_n": 0}
        self.ep_worker = {k: torch.zeros(self.n_workers, dtype=torch.float64)
                          for k in ("cav_sum", "cav_n", "rsu_sum", "rsu_n")}

    def _log_row(self) -> dict:
        wall = time.perf_counter() - self.t_start
        win = self.window
        row = {"step": self.frames, "iteration": self.iteration, "episode": self.episode, "wall_s": round(wall, 3),
               "steps_per_s": round(self.frames_this_session / wall, 3) if wall > 0 else None,
               "noise_std": round(self.agent.noise_std, 6),
               "cav_reward": win["cav_sum"] / win["cav_n"] if win["cav_n"] else None,
               "rsu_reward": win["rsu_sum"] / win["rsu_n"] if win["rsu_n"] else None}
        for name in REWARD_TERMS:
            row[f"cav_r_{name}"] = win.get(f"r_{name}", 0.0) / win["cav_n"] if win["cav_n"] else None
        row["shield_clip_rate"] = win["clip"] / win["decisions"] if win.get("decisions") else None
        if "cav_req" in self.agent.learners:
            row["req_reward"] = win.get("req_sum", 0.0) / win["cav_n"] if win["cav_n"] else None
            row["req_items"] = win.get("req_items", 0.0) / win["cav_n"] if win["cav_n"] else None
        for name, learner in self.agent.learners.items():
            row.update({f"{name}_updates": learner.updates, f"{name}_buffer": len(learner),
                        f"{name}_loss_value": learner.last.get("loss_value"),
                        f"{name}_loss_actor": learner.last.get("loss_actor"), f"{name}_q": learner.last.get("q")})
        row.update({"last_ttc_mean_s": self.last_episode.get("ttc_mean_s"),
                    "last_cr_ratio": self.last_episode.get("cr_ratio"),
                    "last_collisions": self.last_episode.get("collisions")})
        self._log.write("progress", row)
        self._reset_window()
        return row

    @property
    def frames_this_session(self) -> int:
        """Environment steps taken since this process started or resumed the run (for the step rate)."""
        return self.frames - getattr(self, "_session_start_frames", 0)

    # ------------------------------------------------------------------------------------------ checkpoints
    def _policy_file(self, path: Path) -> None:
        heads = self.agent.policy_heads()
        agents = self.config.agents
        save_policy(path, self.env_layout, heads["hidden"], heads["cav"], heads["rsu"],
                    {**action_settings(agents), "request_learner": agents.request_learner,
                     "request_base": agents.request_base}, heads["obs_norm"],
                    {"kind": "maddpg", "trainer": "isac-cosim train", "steps": self.frames, "episodes": self.episode,
                     "seed": self.config.seed, "scenario": str(self.setup.scenario)}, heads["req"] or None)

    def save_checkpoint(self) -> Path:
        """Write ``checkpoints/step-N`` (atomically), point ``LATEST`` at it, refresh ``policy.pt``, prune."""
        try:
            return self._save_checkpoint()
        except OSError as exc:
            raise UserError(f"{self.setup.out_dir / 'checkpoints'}: cannot write the checkpoint of step "
                            f"{self.frames} ({exc.strerror or exc}); the previous one is intact") from None

    def _save_checkpoint(self) -> Path:
        root = self.setup.out_dir / "checkpoints"
        root.mkdir(exist_ok=True)
        final = root / f"step-{self.frames:010d}"
        tmp = root / (final.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        log = [torch.stack(list(part)) for part in zip(*self.action_log)] if self.action_log else None
        state = {"format": STATE_FORMAT, "frames": self.frames, "iteration": self.iteration, "episode": self.episode,
                 "in_episode": self.in_episode, "active": self.active.clone(), "obs": self.obs,
                 "action_log": log, "builder": self.builder.state_dict(), "agent": self.agent.state_dict(),
                 "rng": torch.get_rng_state(),
                 "cuda_rng": torch.cuda.get_rng_state_all() if self.device.type == "cuda" else None,
                 "window": dict(self.window), "ep_stats": dict(self.ep_stats),
                 "ep_worker": {k: v.clone() for k, v in self.ep_worker.items()}, "last_episode": self.last_episode,
                 "config": to_dict(self.config), "layout": dataclasses.asdict(self.env_layout),
                 "scenario": str(self.setup.scenario), "buffers": self.config.train.save_buffers,
                 "buffer_sizes": {name: len(buf) for learner in self.agent.learners.values()
                                  for name, buf in learner.buffers().items()}}
        torch.save(state, tmp / "state.pt")
        if self.config.train.save_buffers:
            (tmp / "buffers").mkdir(exist_ok=True)
            for learner in self.agent.learners.values():
                learner.flush()
                for name, buf in learner.buffers().items():
                    if len(buf):  # an empty (uninitialised) storage has nothing to write
                        buf.dumps(tmp / "buffers" / name)
        self._policy_file(tmp / "policy.pt")
        shutil.rmtree(final, ignore_errors=True)
        tmp.rename(final)
        pointer = root / (LATEST + ".tmp")
        pointer.write_text(final.name + "\n")
        pointer.replace(root / LATEST)
        self._policy_file(self.setup.out_dir / "policy.pt")
        done = sorted(p for p in root.glob("step-*") if p.is_dir() and not p.name.endswith(".tmp"))
        for old in done[:-self.config.train.keep_checkpoints]:
            shutil.rmtree(old, ignore_errors=True)
        self.last_checkpoint_frames = self.frames
        return final

    def _load_checkpoint(self) -> int:
        root = self.setup.out_dir / "checkpoints"
        pointer = root / LATEST
        if not pointer.is_file():
            raise UserError(f"{self.setup.out_dir}: nothing to resume (no checkpoints/{LATEST})")
        folder = root / pointer.read_text().strip()
        path = folder / "state.pt"
        if not path.is_file():
            raise UserError(f"{path}: checkpoint not found")
        state = self._load_agent_state(path)
        if state["buffers"]:
            for learner in self.agent.learners.values():
                for name, buf in learner.buffers().items():
                    if not state["buffer_sizes"].get(name):
                        continue
                    try:
                        buf.loads(folder / "buffers" / name)
                    except Exception as exc:  # missing or torn memmap files
                        raise UserError(f"{folder / 'buffers' / name}: damaged replay buffer "
                                        f"({type(exc).__name__})") from None
        else:
            print(f"isac-cosim: warning: {path} holds no replay buffers (train.save_buffers: false): training goes "
                  "on with empty buffers, not bit for bit", file=sys.stderr)
        torch.set_rng_state(state["rng"])
        if state.get("cuda_rng") is not None and self.device.type == "cuda":
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        self.frames, self.iteration, self.episode = state["frames"], state["iteration"], state["episode"]
        self.in_episode, self.active, self.obs = state["in_episode"], state["active"], state["obs"]
        log = state["action_log"]
        self.action_log = list(zip(*[part.unbind(0) for part in log])) if log is not None else []
        self.builder.load_state_dict(state["builder"])
        self.window, self.ep_stats, self.ep_worker = state["window"], state["ep_stats"], state["ep_worker"]
        self.last_episode = state["last_episode"]
        self.last_checkpoint_frames = self.frames
        self._session_start_frames = self.frames
        return self.frames

    def _load_agent_state(self, path: Path, ignore: tuple[str, ...] = ()) -> dict:
        """Read a training state, check it against this run (:meth:`_check_compatible`) and load the agent from it;
        returns the state. One-line UserErrors for an unreadable, foreign, incompatible or damaged file."""
        try:
            state = torch.load(path, map_location="cpu", weights_only=False)
        except Exception as exc:  # a truncated or overwritten file: torch raises many kinds
            raise UserError(f"{path}: damaged checkpoint, not readable ({type(exc).__name__})") from None
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            raise UserError(f"{path}: not a training checkpoint (expected format {STATE_FORMAT!r})")
        try:
            self._check_compatible(path, state, ignore)
            self.agent.load_state_dict(state["agent"])
        except (KeyError, TypeError, RuntimeError, ValueError) as exc:
            raise UserError(f"{path}: damaged checkpoint ({str(exc).splitlines()[0][:160]})") from None
        return state

    def _warm_start(self, path: Path) -> None:
        """Start from a training state without its replay buffers (module docstring): the agent's networks,
        target networks, optimisers, normalisers and noise, the counters and the RNG state; the episode that was
        running is abandoned and the next one starts. The configuration may differ in ``train.*`` only."""
        state = self._load_agent_state(path, ignore=("train.",))
        torch.set_rng_state(state["rng"])
        self.frames, self.iteration = int(state["frames"]), int(state["iteration"])
        self.episode = int(state["episode"]) + (1 if state["in_episode"] else 0)
        self.in_episode = False
        self.last_checkpoint_frames = self.frames
        self._session_start_frames = self.frames
        self.last_episode = state.get("last_episode", {})
        print(f"isac-cosim: warm start from {path} at step {self.frames}, episode {self.episode}: networks, "
              "optimisers, normalisers and counters restored; the replay buffers start empty", file=sys.stderr)

    def _check_compatible(self, path: Path, state: dict, ignore: tuple[str, ...] = ()) -> None:
        """Refuse a checkpoint whose spaces or configuration differ from this run's, naming the first mismatch
        (keys starting with one of ``ignore`` may differ)."""
        saved_layout = state["layout"]
        for key, have in dataclasses.asdict(self.env_layout).items():
            if saved_layout.get(key) != have:
                raise UserError(f"{path}: checkpoint {key} = {saved_layout.get(key)}, but the environment has {have} "
                                "(the scenario, agents.n_cav_slots, agents.n_candidates, voi.n_slots or the package "
                                "version differ)")
        saved = _flat(to_dict(load_config(None, [], extra=state["config"])))  # keys added since: their defaults
        now = _flat(to_dict(self.config))
        for key in sorted(set(saved) | set(now)):
            if key.startswith(ignore) if ignore else False:
                continue
            if saved.get(key) != now.get(key):
                raise UserError(f"{path}: checkpoint trained with {key} = {saved.get(key)!r}, this run has "
                                f"{now.get(key)!r}")
        same = (Path(state["scenario"]).name == Path(self.setup.scenario).name if ignore  # another machine's path
                else state["scenario"] == str(self.setup.scenario))
        if not same:
            raise UserError(f"{path}: checkpoint trained on {state['scenario']}, this run is on {self.setup.scenario}")

    def _replay_episode(self) -> None:
        """Bring the environments back to the checkpoint's step of the current episode (module docstring)."""
        pool, saved = self._pool, self._obs
        obs = pool.reset(self._episode_seeds(self.episode))
        for acts in self.action_log:
            obs = pool.step(*acts)
        obs = obs.select("cav", "rsu", "phase_long")
        same = all(torch.equal(obs.get(k), saved.get(k)) for k in saved.keys(True, True))
        if not same:
            raise UserError(f"{self.setup.out_dir}: replaying episode {self.episode} did not reproduce the "
                            "checkpoint's observations (scenario files or SUMO changed?); cannot resume bit for bit")


def train(setup: TrainSetup, on_progress: Callable[[dict], None] | None = None) -> dict:
    """Run (or resume) a training run; returns the last progress row."""
    pin_threads()
    trainer = Trainer(setup)
    try:
        trainer.open()
        return trainer.run(on_progress)
    finally:
        trainer.close()
