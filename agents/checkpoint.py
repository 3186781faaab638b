"""Policy checkpoints: actors that map environment observations to actions (``ckpt:PATH`` policies).

A checkpoint is a ``torch.save`` dict:

* ``format``: ``"isac-cosim/policy-v1"``;
* ``layout``: the environment layout it was trained on (``cav_obs_dim``, ``cav_act_dim``, ``rsu_obs_dim``,
  ``rsu_act_dim``, ``n_candidates``, ``n_slots``);
* ``cav_actor`` / ``rsu_actor``: ``{"hidden": [...], "state_dict": ...}`` of an MLP (ReLU hidden layers, tanh
  output in [−1, 1]), shared by all agents of its group (parameter sharing, as in MADDPG per group);
* ``meta``: free-form (trainer, seed, steps).

A ``ckpt:`` policy is evaluated through the environment core (``isac_cosim/env/core.py``), so that it sees exactly
the observations it was trained on. Errors (missing file, not a checkpoint, a layout that does not match the
environment's spaces) are one-line :class:`UserError` messages.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from isac_cosim.errors import UserError

FORMAT = "isac-cosim/policy-v1"
LAYOUT_KEYS = ("cav_obs_dim", "cav_act_dim", "rsu_obs_dim", "rsu_act_dim", "n_candidates", "n_slots")


def mlp(in_dim: int, out_dim: int, hidden: list[int]):  # noqa: ANN201 - torch.nn.Sequential
    import torch.nn as nn

    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers += [nn.Linear(last, h), nn.ReLU()]
        last = h
    layers += [nn.Linear(last, out_dim), nn.Tanh()]
    return nn.Sequential(*layers)


@dataclass
class Checkpoint:
    path: Path
    layout: dict[str, int]
    cav_actor: Any
    rsu_actor: Any
    meta: dict

    def check_layout(self, layout: Any) -> None:
        """Raise UserError unless the environment layout equals the checkpoint's."""
        for key in LAYOUT_KEYS:
            want, have = self.layout.get(key), getattr(layout, key)
            if want != have:
                raise UserError(f"{self.path}: checkpoint {key} = {want}, but the environment has {have} "
                                "(agents.n_candidates, voi.n_slots or the package version differ)")

    def act(self, cav_obs: np.ndarray, rsu_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic actions (N, a_cav), (R, a_rsu) in [−1, 1]."""
        import torch

        with torch.no_grad():
            a_cav = self.cav_actor(torch.from_numpy(np.ascontiguousarray(cav_obs, np.float32))).numpy()
            a_rsu = self.rsu_actor(torch.from_numpy(np.ascontiguousarray(rsu_obs, np.float32))).numpy()
        return a_cav, a_rsu


def save_checkpoint(path: str | Path, layout: Any, cav_hidden: list[int], rsu_hidden: list[int], cav_state: dict,
                    rsu_state: dict, meta: dict | None = None) -> Path:
    import torch

    data = {"format": FORMAT, "layout": {k: int(getattr(layout, k)) for k in LAYOUT_KEYS},
            "cav_actor": {"hidden": list(cav_hidden), "state_dict": cav_state},
            "rsu_actor": {"hidden": list(rsu_hidden), "state_dict": rsu_state}, "meta": meta or {}}
    path = Path(path)
    torch.save(data, path)
    return path


def random_checkpoint(path: str | Path, layout: Any, hidden: list[int] = (64, 64), seed: int = 0) -> Path:
    """A checkpoint of randomly initialised actors (tests, smoke runs, a starting point for trainers)."""
    import torch

    torch.manual_seed(seed)
    cav = mlp(layout.cav_obs_dim, layout.cav_act_dim, list(hidden))
    rsu = mlp(layout.rsu_obs_dim, layout.rsu_act_dim, list(hidden))
    return save_checkpoint(path, layout, list(hidden), list(hidden), cav.state_dict(), rsu.state_dict(),
                           {"kind": "random", "seed": seed})


def load_checkpoint(path: str | Path) -> Checkpoint:
    import torch

    p = Path(path)
    if not p.is_file():
        raise UserError(f"{p}: checkpoint not found")
    try:
        data = torch.load(p, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a non-checkpoint file
        raise UserError(f"{p}: not a readable checkpoint ({type(exc).__name__})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise UserError(f"{p}: not an isac-cosim policy checkpoint (expected format {FORMAT!r})")
    try:
        layout = {k: int(data["layout"][k]) for k in LAYOUT_KEYS}
        actors = []
        for group, in_key, out_key in (("cav_actor", "cav_obs_dim", "cav_act_dim"),
                                       ("rsu_actor", "rsu_obs_dim", "rsu_act_dim")):
            net = mlp(layout[in_key], layout[out_key], list(data[group]["hidden"]))
            net.load_state_dict(data[group]["state_dict"])
            net.eval()
            actors.append(net)
    except (KeyError, TypeError, RuntimeError) as exc:
        raise UserError(f"{p}: damaged checkpoint ({str(exc).splitlines()[0][:120]})") from None
    return Checkpoint(p, layout, actors[0], actors[1], dict(data.get("meta", {})))


class CheckpointPolicy:
    """A trained policy. It acts on environment observations, so the runner drives it through the environment core
    (``env_driven``) instead of :meth:`CoSimulation.step`."""

    env_driven = True

    def __init__(self, checkpoint: Checkpoint) -> None:
        self.checkpoint = checkpoint
        self.name = f"ckpt:{checkpoint.path}"

    def reset(self, seed: int) -> None:
        pass

    def act(self, cav_obs: np.ndarray, rsu_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.checkpoint.act(cav_obs, rsu_obs)
