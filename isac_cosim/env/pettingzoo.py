"""PettingZoo ``ParallelEnv`` over the co-simulation (see ``env/__init__.py`` for the summary card)."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from isac_cosim.config import Config
from isac_cosim.env.core import EnvCore


class IsacParallelEnv(ParallelEnv):
    """CAV and RSU agents of one SUMO scenario; one ``step`` is one short-term slot (``env/core.py``)."""

    metadata = {"name": "isac_cosim_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, scenario: str | Path, config: Config | None = None, *, route_files: Sequence[str] | None = None,
                 duration_s: float | None = None, n_cav_slots: int | None = None, isolate: bool | None = None):
        super().__init__()
        self.core = EnvCore(scenario, config, route_files=route_files, duration_s=duration_s,
                            n_cav_slots=n_cav_slots, isolate=isolate)
        lay = self.core.layout
        self.cav_names = [f"cav_{i}" for i in range(lay.n_cav)]
        self.rsu_names = [f"rsu_{r}" for r in range(lay.n_rsu)]
        self.possible_agents = self.cav_names + self.rsu_names
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.cav_names)} | {a: i for i, a in enumerate(self.rsu_names)}
        self._spaces = {
            "cav": (spaces.Box(-np.inf, np.inf, (lay.cav_obs_dim,), np.float32),
                    spaces.Box(-1.0, 1.0, (lay.cav_act_dim,), np.float32)),
            "rsu": (spaces.Box(-np.inf, np.inf, (lay.rsu_obs_dim,), np.float32),
                    spaces.Box(-1.0, 1.0, (lay.rsu_act_dim,), np.float32)),
        }

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Box:
        return self._spaces[agent.split("_")[0]][0]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Box:
        return self._spaces[agent.split("_")[0]][1]

    def _live(self) -> list[str]:
        core = self.core
        if core.finished:
            return []
        return [self.cav_names[i] for i in np.flatnonzero(core.cav_alive)] + list(self.rsu_names)

    def _obs(self, names: Sequence[str]) -> dict[str, np.ndarray]:
        core = self.core
        idx = self._index
        return {a: (core.cav_obs[idx[a]] if a[0] == "c" else core.rsu_obs[idx[a]]).copy() for a in names}

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.core.reset(seed)
        self.agents = self._live()
        phase = "long"
        infos = {a: {"phase": phase} for a in self.agents}
        return self._obs(self.agents), infos

    def step(self, actions: dict[str, Any]):
        core = self.core
        lay = core.layout
        before = list(self.agents)
        cav_act = np.zeros((lay.n_cav, lay.cav_act_dim))
        rsu_act = np.zeros((lay.n_rsu, lay.rsu_act_dim))
        for name, a in actions.items():
            if name not in self._index:
                raise KeyError(f"unknown agent {name!r}")
            target = cav_act if name[0] == "c" else rsu_act
            arr = np.asarray(a, dtype=np.float64)
            if arr.shape != target.shape[1:]:
                raise ValueError(f"action of {name}: expected shape {target.shape[1:]}, got {arr.shape}")
            target[self._index[name]] = arr
        res = core.step(cav_act, rsu_act)
        after = self._live()
        names = list(dict.fromkeys(before + after))
        obs = self._obs(names)
        rewards = {a: float(res.cav_reward[self._index[a]] if a[0] == "c" else res.rsu_reward[self._index[a]])
                   for a in names}
        term = {a: bool(a[0] == "c" and res.cav_terminated[self._index[a]]) for a in names}
        trunc = {a: bool(res.truncated) for a in names}
        phase = "long" if core.t == 0 else "short"
        infos = {a: {"phase": phase, "clipped": res.clipped, "unbound_cavs": core.unbound} for a in names}
        self.agents = [] if res.truncated else after
        return obs, rewards, term, trunc, infos

    def close(self) -> None:
        self.core.close()

    def state(self) -> np.ndarray:
        return np.concatenate([self.core.cav_obs.ravel(), self.core.rsu_obs.ravel()])
