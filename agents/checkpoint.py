"""Policy checkpoints: actors that map environment observations to actions (``ckpt:PATH`` policies).

A checkpoint is a ``torch.save`` dict. Format ``"isac-cosim/policy-v2"`` (written by ``isac-cosim train``):

* ``layout``: the environment layout it was trained on (``cav_obs_dim``, ``cav_act_dim``, ``rsu_obs_dim``,
  ``rsu_act_dim``, ``n_candidates``, ``n_slots``);
* ``cav_action``: the meaning of the CAV's (a₀, a₁) it was trained with, ``"residual"`` or ``"direct"``
  (``agents.cav_action``), and ``residual_accel_mps2`` (Δu_max of the residual). Evaluation applies the
  checkpoint's mode whatever the run's configuration says (a residual policy driven as a direct one would command
  u ≈ the midpoint of the acceleration range);
* ``cav_actor`` / ``rsu_actor``: ``{"hidden": [...], "heads": [state_dict, ...]}``: one MLP per head (ReLU hidden
  layers, tanh output in [−1, 1]); the group's action is the concatenation of its heads' outputs (CAV: the
  long-term (u, α) head, then the short-term request head). Each is shared by all agents of its group;
* ``obs_norm``: None, or ``{"cav": {"loc", "scale"}, "rsu": {...}}``: observations are standardised
  (x − loc)/scale before the actors (``agents.normalize_observations``);
* ``meta``: free-form (trainer, seed, steps).

Format ``"isac-cosim/policy-v1"`` (one head per group, no normalisation, no action mode: the run's
``agents.cav_action`` is used) still loads. A ``ckpt:`` policy is evaluated through the environment core
(``isac_cosim/env/core.py``), deterministically (no exploration noise), so that it sees exactly the observations
it was trained on. Errors (missing file, not a checkpoint, a damaged one, a layout that does not match the
environment's spaces) are one-line :class:`UserError` messages.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from isac_cosim.errors import UserError

FORMAT = "isac-cosim/policy-v2"
FORMAT_V1 = "isac-cosim/policy-v1"
LAYOUT_KEYS = ("cav_obs_dim", "cav_act_dim", "rsu_obs_dim", "rsu_act_dim", "n_candidates", "n_slots")
ACTION_MODES = ("residual", "direct")


def mlp(in_dim: int, out_dim: int, hidden: list[int]):  # noqa: ANN201 - torch.nn.Sequential
    import torch.nn as nn

    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers += [nn.Linear(last, h), nn.ReLU()]
        last = h
    layers += [nn.Linear(last, out_dim), nn.Tanh()]
    return nn.Sequential(*layers)


class _Actor:
    """A group's deterministic actor: optional standardisation, then its heads, concatenated."""

    def __init__(self, heads: list, loc: Any = None, scale: Any = None) -> None:  # noqa: ANN401 - torch tensors
        self.heads, self.loc, self.scale = heads, loc, scale

    def __call__(self, x):  # noqa: ANN001, ANN204 - torch.Tensor
        import torch

        if self.loc is not None:
            x = (x - self.loc) / self.scale
        return torch.cat([h(x) for h in self.heads], dim=-1)


@dataclass
class Checkpoint:
    path: Path
    layout: dict[str, int]
    cav_actor: Any
    rsu_actor: Any
    meta: dict
    cav_action: str | None = None
    """The CAV action mode the policy was trained with (None: a v1 checkpoint, which does not say)."""
    residual_accel_mps2: float | None = None

    def check_layout(self, layout: Any) -> None:
        """Raise UserError unless the environment layout equals the checkpoint's."""
        for key in LAYOUT_KEYS:
            want, have = self.layout.get(key), getattr(layout, key)
            if want != have:
                raise UserError(f"{self.path}: checkpoint {key} = {want}, but the environment has {have} "
                                "(agents.n_candidates, voi.n_slots or the package version differ)")

    def apply_action_mode(self, config: Any) -> Any:  # noqa: ANN401 - isac_cosim.config.Config
        """``config`` with the checkpoint's CAV action mode (unchanged for a v1 checkpoint)."""
        if self.cav_action is None:
            return config
        agents = dataclasses.replace(config.agents, cav_action=self.cav_action,
                                     residual_accel_mps2=self.residual_accel_mps2 or config.agents.residual_accel_mps2)
        return dataclasses.replace(config, agents=agents)

    def act(self, cav_obs: np.ndarray, rsu_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic actions (N, a_cav), (R, a_rsu) in [−1, 1]."""
        import torch

        with torch.no_grad():
            a_cav = self.cav_actor(torch.from_numpy(np.ascontiguousarray(cav_obs, np.float32))).numpy()
            if rsu_obs.shape[0]:
                a_rsu = self.rsu_actor(torch.from_numpy(np.ascontiguousarray(rsu_obs, np.float32))).numpy()
            else:
                a_rsu = np.zeros((0, self.layout["rsu_act_dim"]), np.float32)
        return a_cav, a_rsu


def save_checkpoint(path: str | Path, layout: Any, cav_hidden: list[int], rsu_hidden: list[int], cav_state: dict,
                    rsu_state: dict, meta: dict | None = None) -> Path:
    """A v1 checkpoint (one head per group; kept for tools written against it)."""
    import torch

    data = {"format": FORMAT_V1, "layout": {k: int(getattr(layout, k)) for k in LAYOUT_KEYS},
            "cav_actor": {"hidden": list(cav_hidden), "state_dict": cav_state},
            "rsu_actor": {"hidden": list(rsu_hidden), "state_dict": rsu_state}, "meta": meta or {}}
    path = Path(path)
    torch.save(data, path)
    return path


def save_policy(path: str | Path, layout: Any, hidden: Sequence[int], cav_heads: list[dict], rsu_heads: list[dict],
                cav_action: str, residual_accel_mps2: float, obs_norm: dict | None = None,
                meta: dict | None = None) -> Path:
    """Write a v2 checkpoint atomically (a ``.tmp`` file renamed into place)."""
    import torch

    if cav_action not in ACTION_MODES:
        raise ValueError(f"cav_action: expected one of {ACTION_MODES}, got {cav_action!r}")
    data = {"format": FORMAT, "layout": {k: int(getattr(layout, k)) for k in LAYOUT_KEYS},
            "cav_action": cav_action, "residual_accel_mps2": float(residual_accel_mps2),
            "cav_actor": {"hidden": list(hidden), "heads": list(cav_heads)},
            "rsu_actor": {"hidden": list(hidden), "heads": list(rsu_heads)}, "obs_norm": obs_norm, "meta": meta or {}}
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(data, tmp)
    tmp.replace(path)
    return path


def random_checkpoint(path: str | Path, layout: Any, hidden: list[int] = (64, 64), seed: int = 0) -> Path:
    """A checkpoint of randomly initialised actors (tests, smoke runs, a starting point for trainers)."""
    import torch

    torch.manual_seed(seed)
    cav = mlp(layout.cav_obs_dim, layout.cav_act_dim, list(hidden))
    rsu = mlp(layout.rsu_obs_dim, layout.rsu_act_dim, list(hidden))
    return save_checkpoint(path, layout, list(hidden), list(hidden), cav.state_dict(), rsu.state_dict(),
                           {"kind": "random", "seed": seed})


def _heads(data: dict, group: str, in_dim: int, out_dim: int, version: str) -> list:
    actor = data[group]
    hidden = [int(h) for h in actor["hidden"]]
    states = [actor["state_dict"]] if version == FORMAT_V1 else list(actor["heads"])
    nets = []
    for state in states:
        out = int(state[max((k for k in state if k.endswith(".weight")), key=lambda k: int(k.split(".")[0]))]
                  .shape[0])
        net = mlp(in_dim, out, hidden)
        net.load_state_dict(state)
        net.eval()
        nets.append(net)
    total = sum(int(n[-2].out_features) for n in nets)
    if nets and total != out_dim:
        raise KeyError(f"{group} heads give {total} actions, the layout says {out_dim}")
    return nets


def load_checkpoint(path: str | Path) -> Checkpoint:
    import torch

    p = Path(path)
    if not p.is_file():
        raise UserError(f"{p}: checkpoint not found")
    try:
        data = torch.load(p, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a non-checkpoint file
        raise UserError(f"{p}: not a readable checkpoint ({type(exc).__name__})") from None
    version = data.get("format") if isinstance(data, dict) else None
    if version not in (FORMAT, FORMAT_V1):
        raise UserError(f"{p}: not an isac-cosim policy checkpoint (expected format {FORMAT!r} or {FORMAT_V1!r})")
    try:
        layout = {k: int(data["layout"][k]) for k in LAYOUT_KEYS}
        norm = data.get("obs_norm") if version == FORMAT else None
        actors = []
        for group, in_key, out_key, norm_key in (("cav_actor", "cav_obs_dim", "cav_act_dim", "cav"),
                                                 ("rsu_actor", "rsu_obs_dim", "rsu_act_dim", "rsu")):
            heads = _heads(data, group, layout[in_key], layout[out_key], version)
            stats = norm.get(norm_key) if norm else None
            loc = scale = None
            if stats is not None:
                loc, scale = stats["loc"].float(), stats["scale"].float()
                if loc.shape != (layout[in_key],) or scale.shape != (layout[in_key],):
                    raise KeyError(f"obs_norm.{norm_key} has shape {tuple(loc.shape)}, expected ({layout[in_key]},)")
            actors.append(_Actor(heads, loc, scale))
        mode = data.get("cav_action") if version == FORMAT else None
        if version == FORMAT and mode not in ACTION_MODES:
            raise KeyError(f"cav_action {mode!r} is not one of {ACTION_MODES}")
        residual = float(data["residual_accel_mps2"]) if version == FORMAT else None
    except (KeyError, TypeError, RuntimeError, ValueError, AttributeError) as exc:
        raise UserError(f"{p}: damaged checkpoint ({str(exc).splitlines()[0][:120]})") from None
    return Checkpoint(p, layout, actors[0], actors[1], dict(data.get("meta", {})), mode, residual)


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
