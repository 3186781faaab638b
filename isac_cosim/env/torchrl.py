"""A TorchRL-native environment over the same core as the PettingZoo env (the training path).

TorchRL's ``PettingZooWrapper`` costs 10–100× the raw step at 16–100 agents on this machine (per-agent spec
encoding and attribute lookups), so :class:`IsacTorchEnv` is written directly against :class:`EnvCore` with one
tensor per group:

* ``("cav", "observation")`` (N, d_cav) float32, ``("cav", "mask")`` (N,) bool (slot bound and alive),
  ``("cav", "position")`` (N, 2) float32 (for centralised critics' neighbour choice in training only; never an
  actor input),
  ``("cav", "action")`` (N, 2) in [−1, 1], ``("cav", "reward")`` (N, 1) (the long-term transition's reward, set on
  the step that closes the long-term slot, MODEL 14.1), ``("cav", "reward_terms")`` (N, 4),
  ``("cav", "executed")`` (N, 2) (the executed, shielded actions of the current long-term slot),
  ``("cav", "terminated")`` (N, 1) bool (a collision ended the transition), ``("cav", "truncated")`` (N, 1) (the
  CAV left the network in the step, or the episode ended), ``("cav", "done")`` either;
* ``("rsu", ...)`` the same with R agents (always alive);
* root ``done``/``terminated``/``truncated`` (1,): the episode ends (truncation at ``time.duration_s``);
* ``("phase_long",)`` (1,) bool: the next step is the first short-term slot of a long-term slot.

Train with ``use_mask``-style losses: multiply per-agent losses by the time-t ``mask``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from isac_cosim.config import Config
from isac_cosim.env.core import EnvCore
from isac_cosim.env.features import FeatureLayout, cav_layout, rsu_layout


def observation_spec(features: FeatureLayout, k: int) -> Bounded | Unbounded:
    """The spec of k observation vectors with these features: ``Bounded`` by the features' ranges
    (``env/features.py``) where every range is finite, else ``Unbounded``. TorchRL's ``Bounded.rand()`` draws uniformly
    in [low, high], which is NaN for an infinite bound (``Unbounded`` draws normals), so a vector with an unclipped
    feature keeps ``Unbounded``; both groups have such features (e.g. the own speed), so the specs are unchanged."""
    low, high = features.low(), features.high()
    if np.isfinite(low).all() and np.isfinite(high).all():
        return Bounded(torch.from_numpy(low).expand(k, -1).clone(), torch.from_numpy(high).expand(k, -1).clone(),
                       (k, features.width), dtype=torch.float32)
    return Unbounded((k, features.width), dtype=torch.float32)


class IsacTorchEnv(EnvBase):
    """One short-term slot per step; see the module docstring."""

    batch_locked = True

    def __init__(self, scenario: str | Path, config: Config | None = None, *, route_files: Sequence[str] | None = None,
                 duration_s: float | None = None, n_cav_slots: int | None = None, isolate: bool | None = None,
                 device: str | torch.device = "cpu", base_policy=None):
        super().__init__(device=device, batch_size=torch.Size([]))
        self.core = EnvCore(scenario, config, route_files=route_files, duration_s=duration_s,
                            n_cav_slots=n_cav_slots, isolate=isolate, base_policy=base_policy)
        lay = self.core.layout
        n, r = lay.n_cav, lay.n_rsu

        def group(k: int, features: FeatureLayout, act_dim: int) -> tuple[Composite, Composite, Composite, Composite]:
            obs = Composite(observation=observation_spec(features, k), mask=Binary(shape=(k,), dtype=torch.bool),
                            shape=(k,))
            act = Composite(action=Bounded(-1.0, 1.0, (k, act_dim), dtype=torch.float32), shape=(k,))
            rew = Composite(reward=Unbounded((k, 1), dtype=torch.float32), shape=(k,))
            done = Composite(done=Binary(shape=(k, 1), dtype=torch.bool),
                             terminated=Binary(shape=(k, 1), dtype=torch.bool),
                             truncated=Binary(shape=(k, 1), dtype=torch.bool), shape=(k,))
            return obs, act, rew, done

        cav = group(n, cav_layout(lay.n_slots, lay.n_candidates), lay.cav_act_dim)
        cav[0]["position"] = Unbounded((n, 2), dtype=torch.float32)
        cav[0]["executed"] = Bounded(-1.0, 1.0, (n, lay.cav_act_dim), dtype=torch.float32)
        cav[2]["reward_terms"] = Unbounded((n, 4), dtype=torch.float32)
        rsu = group(r, rsu_layout(), lay.rsu_act_dim)
        self.observation_spec = Composite(cav=cav[0], rsu=rsu[0], phase_long=Binary(shape=(1,), dtype=torch.bool))
        self.action_spec = Composite(cav=cav[1], rsu=rsu[1])
        self.reward_spec = Composite(cav=cav[2], rsu=rsu[2])
        self.done_spec = Composite(done=Binary(shape=(1,), dtype=torch.bool),
                                   terminated=Binary(shape=(1,), dtype=torch.bool),
                                   truncated=Binary(shape=(1,), dtype=torch.bool), cav=cav[3], rsu=rsu[3])
        self._n, self._r = n, r

    def _observation(self, cav_term: np.ndarray, cav_left: np.ndarray, truncated: bool) -> dict:
        core = self.core
        r = self._r
        term_c = torch.from_numpy(cav_term.copy()).unsqueeze(-1)
        trunc_c = torch.from_numpy(cav_left.copy()).unsqueeze(-1) | truncated
        trunc_r = torch.full((r, 1), truncated)
        return {
            "cav": {"observation": torch.from_numpy(core.cav_obs.copy()),
                    "mask": torch.from_numpy(core.cav_alive.copy()),
                    "position": torch.from_numpy(core.cav_pos_m.copy()),
                    "executed": torch.from_numpy(core.cav_executed.copy()),
                    "terminated": term_c, "truncated": trunc_c, "done": term_c | trunc_c},
            "rsu": {"observation": torch.from_numpy(core.rsu_obs.copy()), "mask": torch.ones(r, dtype=torch.bool),
                    "terminated": torch.zeros(r, 1, dtype=torch.bool), "truncated": trunc_r, "done": trunc_r.clone()},
            "phase_long": torch.tensor([core.t == 0]),
            "done": torch.tensor([truncated]), "terminated": torch.tensor([False]),
            "truncated": torch.tensor([truncated]),
        }

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        self.core.reset(self._next_seed)
        self._next_seed = None
        none = np.zeros(self._n, bool)
        out = self._observation(none, none, self.core.finished)
        return self._td(out)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        cav = tensordict.get(("cav", "action")).detach().cpu().numpy()
        rsu = tensordict.get(("rsu", "action")).detach().cpu().numpy()
        res = self.core.step(cav, rsu)
        out = self._observation(res.cav_terminated, res.cav_left, res.truncated)
        out["cav"]["reward"] = torch.from_numpy(res.cav_reward).unsqueeze(-1)
        out["cav"]["reward_terms"] = torch.from_numpy(res.reward_terms)
        out["rsu"]["reward"] = torch.from_numpy(res.rsu_reward).unsqueeze(-1)
        return self._td(out)

    def _td(self, out: dict) -> TensorDict:
        out["cav"] = TensorDict(out["cav"], batch_size=[self._n])
        out["rsu"] = TensorDict(out["rsu"], batch_size=[self._r])
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        self._next_seed = seed

    _next_seed: int | None = None

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Close the co-simulation (SUMO), then TorchRL's own bookkeeping."""
        self.core.close()
        super().close(raise_if_closed=raise_if_closed) if "raise_if_closed" in EnvBase.close.__code__.co_varnames \
            else super().close()
