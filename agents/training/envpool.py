"""W environments stepped in lockstep: the trainer's data collection (the batches of
:class:`isac_cosim.env.torchrl.IsacTorchEnv`, W at a time).

``workers = 1`` steps the environment in the trainer's process; ``workers > 1`` runs one environment per child
process (``spawn``; libsumo holds one simulation per process) behind a pipe (:mod:`isac_cosim.workers`). Each call
sends every worker its command, then collects the answers in worker order, so the result does not depend on timing:
the same seeds and actions give the same batch with any number of processes.

Batches are TensorDicts of batch size [W] with the environment's keys: ``("cav", "observation"|"mask"|"position")``
(W, N, …), ``("rsu", "observation")`` (W, R, e), ``"phase_long"`` (W,) and, after a step, ``("cav"|"rsu",
"reward")`` (W, ·, 1), ``("cav", "reward_terms")`` (W, N, 4), ``("cav", "terminated")`` (W, N, 1) (a collision
ended the long-term transition), ``("cav", "left")`` (W, N, 1) (the CAV left the network in the step),
``("cav", "executed")`` (W, N, 2) (the executed, shielded actions of the long-term slot), ``("cav", "risky")``
(W, N) (the emergency rule fired), ``("cav", "clipped")`` (W, N) (the shield cut the residual), ``"closes_long"``
(W,) and ``"truncated"`` (W,).

Each environment rides on the base policy ``agents.base_policy`` (``agents.policy.make_policy``), built in the
process that runs it.
"""

from __future__ import annotations

import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from agents.policy import make_base_policy, make_request_base
from isac_cosim import workers
from isac_cosim.config import Config
from isac_cosim.env.core import EnvCore
from isac_cosim.errors import UserError
from isac_cosim.threads import pin_threads


@dataclass(frozen=True)
class EnvSpec:
    """What a worker needs to build its environment (picklable)."""

    scenario: str
    config: Config
    route_files: tuple[str, ...] | None
    n_cav_slots: int


class _LocalEnv:
    """One environment core and the arrays the pool exchanges: the keys and values of
    :class:`isac_cosim.env.torchrl.IsacTorchEnv` (the same terminated/left conventions), read from :class:`EnvCore`
    directly. TorchRL's ``EnvBase.step`` bookkeeping (spec and done-key processing, about 2 ms per step on tiny) is
    skipped; ``test_train`` checks that the batches equal ``IsacTorchEnv``'s."""

    def __init__(self, spec: EnvSpec) -> None:
        base = make_base_policy(spec.config)
        self.core = EnvCore(spec.scenario, spec.config, route_files=spec.route_files, n_cav_slots=spec.n_cav_slots,
                            base_policy=base, request_base=make_request_base(spec.config))
        self.layout = self.core.layout

    def _obs(self) -> dict:
        core = self.core
        return {("cav", "observation"): core.cav_obs.copy(), ("cav", "mask"): core.cav_alive.copy(),
                ("cav", "position"): core.cav_pos_m.copy(), ("rsu", "observation"): core.rsu_obs.copy(),
                ("phase_long",): np.array([core.t == 0])}

    def reset(self, seed: int) -> dict:
        self.core.reset(int(seed))
        return self._obs()

    def step(self, cav_action: np.ndarray, rsu_action: np.ndarray, req_action: np.ndarray | None = None) -> dict:
        res = self.core.step(cav_action, rsu_action, req_action)
        out = self._obs()
        out[("cav", "reward")] = res.cav_reward[:, None]
        out[("cav", "reward_terms")] = res.reward_terms
        out[("cav", "terminated")] = res.cav_terminated[:, None]
        out[("cav", "left")] = res.cav_left[:, None]
        out[("cav", "executed")] = self.core.cav_executed.copy()
        out[("cav", "risky")] = self.core.cav_risky.copy()
        out[("cav", "clipped")] = self.core.cav_clipped.copy()
        out[("rsu", "reward")] = res.rsu_reward[:, None]
        out[("truncated",)] = np.array([res.truncated])
        out[("closes_long",)] = np.array([res.closes_long])
        if self.core.requests is not None:
            n = self.layout.n_cav
            r = res.request_reward if res.request_reward is not None else np.zeros(n, np.float32)
            i = res.request_items if res.request_items is not None else np.zeros(n, np.int64)
            out[("cav", "request_reward")] = r[:, None]
            out[("cav", "request_items")] = i[:, None]
        return out

    def summary(self) -> dict:
        sim = self.core.sim
        return sim.summary() if sim is not None else {}

    def close(self) -> None:
        self.core.close()


def _error(exc: Exception) -> tuple[str, bool, str]:
    """What the trainer raises for a worker's exception: (its type's name, whether it is a UserError, the message or
    the traceback)."""
    message = str(exc) if isinstance(exc, UserError) else traceback.format_exc(limit=4)
    return type(exc).__name__, isinstance(exc, UserError), message


def _layout(env: _LocalEnv) -> object:
    return env.layout


def _worker(spec: EnvSpec, conn) -> None:
    pin_threads()
    torch.set_num_threads(1)
    workers.serve(conn, lambda: _LocalEnv(spec), hello=_layout, error=_error, stop_on_error=True)


class EnvPool:
    """See the module docstring."""

    def __init__(self, scenario: str | Path, config: Config, n_workers: int, *, n_cav_slots: int,
                 route_files: Sequence[str] | None = None) -> None:
        self.spec = EnvSpec(str(scenario), config, tuple(route_files) if route_files else None, int(n_cav_slots))
        self.n = int(n_workers)
        self._local: _LocalEnv | None = None
        self._procs: list = []
        self._conns: list = []
        if self.n == 1:
            self._local = _LocalEnv(self.spec)
            self.layout = self._local.layout
            return
        for _ in range(self.n):
            proc, parent = workers.start(_worker, self.spec)
            self._procs.append(proc)
            self._conns.append(parent)
        layouts = self._gather()
        if any(lay != layouts[0] for lay in layouts):
            self.close()
            raise UserError(f"{scenario}: the worker environments disagree on their layout: {layouts}")
        self.layout = layouts[0]

    def _gather(self) -> list:
        out = []
        for conn in self._conns:
            try:
                status, value = conn.recv()
            except EOFError:
                raise RuntimeError("an environment worker died") from None
            if status == "error":
                kind, user, message = value
                if user:
                    raise UserError(message)
                raise RuntimeError(f"environment worker failed ({kind}):\n{message}")
            out.append(value)
        return out

    def _call(self, cmd: str, per_worker: list[tuple]) -> list:
        if self._local is not None:
            return [getattr(self._local, cmd)(*per_worker[0])]
        for conn, args in zip(self._conns, per_worker):
            conn.send((cmd, args))
        return self._gather()

    @staticmethod
    def _stack(results: list[dict]) -> TensorDict:
        """The workers' answers as one TensorDict of batch size [W]. Built with ``TensorDict._new_unsafe`` (no
        validation: the arrays come from :class:`_LocalEnv` with known shapes; about 7× cheaper than the checked
        constructor, which cost ~0.4 ms per step at paper scale). ``tensordict`` is pinned in ``pyproject.toml``."""
        w = len(results)

        def stacked(key: tuple) -> torch.Tensor:
            if w == 1:
                return torch.from_numpy(results[0][key]).unsqueeze(0)
            return torch.from_numpy(np.stack([r[key] for r in results]))

        groups: dict[str, dict] = {}
        source: dict = {}
        for key in results[0]:
            if len(key) == 2:
                groups.setdefault(key[0], {})[key[1]] = stacked(key)
            else:  # the per-worker flags phase_long, truncated, closes_long: (W,)
                source[key[0]] = stacked(key).reshape(w)
        for group, values in groups.items():
            source[group] = TensorDict._new_unsafe(values, batch_size=[w])
        return TensorDict._new_unsafe(source, batch_size=[w])

    def reset(self, seeds: Sequence[int]) -> TensorDict:
        """Start an episode on every worker with its seed."""
        return self._stack(self._call("reset", [(int(s),) for s in seeds]))

    def step(self, cav_action: torch.Tensor, rsu_action: torch.Tensor, req_action: torch.Tensor | None = None
             ) -> TensorDict:
        """One short-term slot on every worker: actions (W, N, 2), (W, R, 2·S) and, with a request learner, the
        request residuals (W, N, C) (then the batch also has ``("cav", "request_reward"|"request_items")``
        (W, N, 1))."""
        cav = cav_action.detach().cpu().numpy().astype(np.float32, copy=False)
        rsu = rsu_action.detach().cpu().numpy().astype(np.float32, copy=False)
        if req_action is None:
            return self._stack(self._call("step", [(cav[w], rsu[w]) for w in range(self.n)]))
        req = req_action.detach().cpu().numpy().astype(np.float32, copy=False)
        return self._stack(self._call("step", [(cav[w], rsu[w], req[w]) for w in range(self.n)]))

    def summaries(self) -> list[dict]:
        """Each worker's run summary of its current episode (``CoSimulation.summary``)."""
        return self._call("summary", [()] * self.n)

    def close(self) -> None:
        """Stop the environments: close the in-process one, or ask each worker process to close and join it
        (terminated after 10 s); idempotent."""
        if self._local is not None:
            self._local.close()
            self._local = None
        for conn in self._conns:
            try:
                conn.send((workers.CLOSE, ()))
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
        self._procs, self._conns = [], []
