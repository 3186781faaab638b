"""PettingZoo ``ParallelEnv`` over the co-simulation (see ``env/__init__.py`` for the summary card).

``step`` returns one info dict shared by all agents of that step (``phase``, ``clipped``, ``unbound_cavs``); copy it
before mutating it.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from isac_cosim.config import Config
from isac_cosim.env.core import EnvCore
from isac_cosim.env.features import cav_layout, rsu_layout


class IsacParallelEnv(ParallelEnv):
    """CAV and RSU agents of one SUMO scenario; one ``step`` is one short-term slot (``env/core.py``)."""

    metadata = {"name": "isac_cosim_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(self, scenario: str | Path, config: Config | None = None, *, route_files: Sequence[str] | None = None,
                 duration_s: float | None = None, n_cav_slots: int | None = None, isolate: bool | None = None,
                 base_policy=None):
        super().__init__()
        self.core = EnvCore(scenario, config, route_files=route_files, duration_s=duration_s,
                            n_cav_slots=n_cav_slots, isolate=isolate, base_policy=base_policy)
        lay = self.core.layout
        self.cav_names = [f"cav_{i}" for i in range(lay.n_cav)]
        self.rsu_names = [f"rsu_{r}" for r in range(lay.n_rsu)]
        self.possible_agents = self.cav_names + self.rsu_names
        self._cav_names_arr = np.array(self.cav_names, dtype=object)
        self.agents: list[str] = []
        self._cav_index = {a: i for i, a in enumerate(self.cav_names)}
        self._rsu_index = {a: i for i, a in enumerate(self.rsu_names)}
        self._index = self._cav_index | self._rsu_index
        cav, rsu = cav_layout(lay.n_slots, lay.n_candidates), rsu_layout()
        self._spaces = {
            "cav": (spaces.Box(cav.low(), cav.high(), (lay.cav_obs_dim,), np.float32),
                    spaces.Box(-1.0, 1.0, (lay.cav_act_dim,), np.float32)),
            "rsu": (spaces.Box(rsu.low(), rsu.high(), (lay.rsu_obs_dim,), np.float32),
                    spaces.Box(-1.0, 1.0, (lay.rsu_act_dim,), np.float32)),
        }
        """Observation bounds: each feature's range (``env/features.py``: its clip bounds, ±inf where unclipped)."""

    @functools.cache  # noqa: B019 - PettingZoo's documented pattern; one env per process
    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation box: (cav_obs_dim,) for ``cav_i``, (rsu_obs_dim,) for ``rsu_r``, float32,
        bounded by each feature's range (``env/features.py``)."""
        return self._spaces[agent.split("_")[0]][0]

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action box in [−1, 1]: (2,) for a CAV (acceleration and steering residuals, MODEL 14.2),
        (2·S,) for an RSU (offset and power of each served vehicle, MODEL 14.5)."""
        return self._spaces[agent.split("_")[0]][1]

    def _live(self) -> list[str]:
        core = self.core
        if core.finished:
            return []
        return [self.cav_names[i] for i in np.flatnonzero(core.cav_alive)] + list(self.rsu_names)

    def _obs(self, names: Sequence[str]) -> dict[str, np.ndarray]:
        core = self.core
        cav, rsu = core.cav_obs.copy(), core.rsu_obs.copy()
        idx = self._index
        return {a: (cav[idx[a]] if a[0] == "c" else rsu[idx[a]]) for a in names}

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.core.reset(seed)
        self.agents = self._live()
        phase = "long"
        infos = {a: {"phase": phase} for a in self.agents}
        return self._obs(self.agents), infos

    def step(self, actions: dict[str, Any]):
        """One short-term slot with the actions of the live agents (missing ones: 0). Returns the PettingZoo
        (observations, rewards, terminations, truncations, infos) of the agents live before or after the step; a CAV
        that left the network is truncated, one that collided terminated."""
        core = self.core
        lay = core.layout
        before = bool(self.agents)
        cav_act = np.zeros((lay.n_cav, lay.cav_act_dim))
        rsu_act = np.zeros((lay.n_rsu, lay.rsu_act_dim))
        cav_index, rsu_index = self._cav_index, self._rsu_index
        rows: tuple[list[int], list[int]] = ([], [])
        values: tuple[list, list] = ([], [])
        for a, v in actions.items():
            i = cav_index.get(a)
            g = 0
            if i is None:
                i = rsu_index.get(a)
                g = 1
                if i is None:
                    raise KeyError(f"unknown agent {a!r}")
            rows[g].append(i)
            values[g].append(v)
        for g, target in enumerate((cav_act, rsu_act)):
            if not rows[g]:
                continue
            try:
                block = np.asarray(values[g], dtype=np.float64)
            except ValueError:
                block = None
            if block is None or block.shape != (len(rows[g]),) + target.shape[1:]:
                names = self.cav_names if g == 0 else self.rsu_names
                bad = next(names[i] for i, v in zip(rows[g], values[g]) if np.shape(v) != target.shape[1:])
                raise ValueError(f"action of {bad}: expected shape {target.shape[1:]}, got {np.shape(actions[bad])}")
            target[rows[g]] = block
        alive_before = core.cav_alive.copy()
        res = core.step(cav_act, rsu_act)
        alive_now = core.cav_alive if not core.finished else np.zeros_like(core.cav_alive)
        alive_after = np.flatnonzero(alive_now)
        cav_idx = np.flatnonzero(alive_before | alive_now) if before else alive_after
        cav_names = self._cav_names_arr[cav_idx].tolist()
        rsu_names = self.rsu_names if (before or not res.truncated) else []
        obs = dict(zip(cav_names, core.cav_obs[cav_idx].copy())) | dict(zip(rsu_names, core.rsu_obs.copy()))
        rewards = dict(zip(cav_names, res.cav_reward[cav_idx].tolist())) | dict(zip(rsu_names,
                                                                                      res.rsu_reward.tolist()))
        term = dict(zip(cav_names, res.cav_terminated[cav_idx].tolist())) | dict.fromkeys(rsu_names, False)
        names = cav_names + list(rsu_names)
        trunc = dict.fromkeys(names, bool(res.truncated)) | {
            a: bool(res.truncated or res.cav_left[i]) for a, i in zip(cav_names, cav_idx.tolist())}
        info = {"phase": "long" if core.t == 0 else "short", "clipped": res.clipped, "unbound_cavs": core.unbound}
        infos = dict.fromkeys(names, info)
        self.agents = [] if res.truncated else self._cav_names_arr[alive_after].tolist() + list(self.rsu_names)
        return obs, rewards, term, trunc, infos

    def close(self) -> None:
        """Close the co-simulation (SUMO) of the current episode."""
        self.core.close()

    def state(self) -> np.ndarray:
        """The global state for centralised critics: every CAV slot's observation, then every RSU's, flattened:
        (N·cav_obs_dim + R·rsu_obs_dim,) float32."""
        return np.concatenate([self.core.cav_obs.ravel(), self.core.rsu_obs.ravel()])
