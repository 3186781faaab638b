"""Policy checkpoints: actors that map environment observations to actions (``ckpt:PATH`` policies).

A checkpoint is a ``torch.save`` dict. Format ``"isac-cosim/policy-v3"`` (written by ``isac-cosim train``):

* ``layout``: the environment layout it was trained on (``cav_obs_dim``, ``cav_act_dim``, ``rsu_obs_dim``,
  ``rsu_act_dim``, ``n_candidates``, ``n_slots``);
* ``action``: the ``agents.*`` keys that give its actions their meaning (:data:`ACTION_KEYS`: the base policy it
  rides on, the residual's authority, the steering residual, the shield; MODEL 14.2). Evaluation applies them
  whatever the run's configuration says, and builds the base policy they name;
* ``cav_actor`` / ``rsu_actor``: ``{"hidden": [...], "heads": [state_dict, ...]}``: one MLP per head (ReLU hidden
  layers, tanh output in [−1, 1]); the group's action is the concatenation of its heads' outputs. Each is shared
  by all agents of its group;
* ``req_actor`` (optional, trained with ``agents.request_learner`` ≠ none, MODEL 14.4): the request learner's actor
  on the CAV observation, C residuals on the priority of ``agents.request_base``; its :data:`REQUEST_KEYS` are in
  ``action`` (absent: ``none``, the base's requests);
* ``obs_norm``: None, or ``{"cav": {"loc", "scale"}, "rsu": {...}}``: observations are standardised
  (x − loc)/scale before the actors (``agents.normalize_observations``);
* ``meta``: free-form (trainer, seed, steps).

The formats ``policy-v1`` and ``policy-v2`` (actors of the unshielded residual with learned request scores, before
MODEL 14) are refused with a message that says so. A ``ckpt:`` policy (:class:`CheckpointPolicy`) is a plain policy
of the co-simulation on its base policy, deterministic (no exploration noise); its observations are the
environment's (``isac_cosim/env/policy.py`` shares the environment core's encoding), so it sees exactly what it was
trained on. Errors (missing file, not a checkpoint, an old or damaged one, a layout that does not match the
environment's spaces) are one-line :class:`UserError` messages.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from isac_cosim.config import Config
from isac_cosim.env.policy import ActorPolicy
from isac_cosim.errors import UserError
from isac_cosim.sim.types import Policy

FORMAT = "isac-cosim/policy-v3"
OLD_FORMATS = ("isac-cosim/policy-v1", "isac-cosim/policy-v2")
LAYOUT_KEYS = ("cav_obs_dim", "cav_act_dim", "rsu_obs_dim", "rsu_act_dim", "n_candidates", "n_slots")
ACTION_KEYS = ("base_policy", "cav_action", "residual_up_mps2", "residual_down_mps2", "steer_residual",
               "steer_offset_max_m", "shield", "shield_react_s", "shield_sigmas")
"""The ``agents.*`` keys a checkpoint carries: what its actions mean (MODEL 14.2)."""
ACTION_MODES = ("residual", "direct")
REQUEST_KEYS = {"request_learner": "none", "request_base": "voi_decision"}
"""The request learner's ``agents.*`` keys a checkpoint may carry, with the value an older checkpoint means."""


def mlp(in_dim: int, out_dim: int, hidden: list[int]):
    """An actor head of the checkpoint format: ``Linear, ReLU`` per hidden size, then ``Linear, Tanh`` (outputs in
    [−1, 1]); (…, in_dim) → (…, out_dim). Same layout as ``agents.networks.actor_mlp``, so trained state dicts load."""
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

    def __init__(self, heads: list, loc: Any = None, scale: Any = None) -> None:
        self.heads, self.loc, self.scale = heads, loc, scale

    def __call__(self, x):
        import torch

        if self.loc is not None:
            x = (x - self.loc) / self.scale
        return torch.cat([h(x) for h in self.heads], dim=-1)


def action_settings(agents: Any) -> dict[str, Any]:
    """The :data:`ACTION_KEYS` of an ``AgentsConfig`` as a plain dict."""
    return {k: getattr(agents, k) for k in ACTION_KEYS}


@dataclass
class Checkpoint:
    """A loaded policy checkpoint (module docstring): its ``layout`` (:data:`LAYOUT_KEYS`), the CAV and RSU actors
    (observations (…, d) → actions in [−1, 1]), the trainer's ``meta`` and the action settings."""

    path: Path
    layout: dict[str, int]
    cav_actor: Any
    rsu_actor: Any
    meta: dict
    action: dict[str, Any]
    """The :data:`ACTION_KEYS` (and :data:`REQUEST_KEYS`) it was trained with."""
    req_actor: Any = None
    """The request learner's actor (observations (…, d_cav) → (…, C)), None without one."""

    @property
    def base_policy(self) -> str:
        """The baseline the checkpoint's residuals ride on (``agents.base_policy`` at training, MODEL 14.2)."""
        return str(self.action["base_policy"])

    def check_layout(self, layout: Any) -> None:
        """Raise UserError unless the environment layout equals the checkpoint's."""
        for key in LAYOUT_KEYS:
            want, have = self.layout.get(key), getattr(layout, key)
            if want != have:
                raise UserError(f"{self.path}: checkpoint {key} = {want}, but the environment has {have} "
                                "(agents.n_candidates, voi.n_slots or the package version differ)")

    def apply_action_mode(self, config: Any) -> Any:
        """``config`` with the checkpoint's :data:`ACTION_KEYS` (the meaning of its actions wins)."""
        agents = dataclasses.replace(config.agents, **self.action)
        return dataclasses.replace(config, agents=agents)

    def act(self, cav_obs: np.ndarray, rsu_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic actions (N, a_cav), (R, a_rsu) in [−1, 1]."""
        return self.act_cav(cav_obs), self.act_rsu(rsu_obs)

    def act_cav(self, cav_obs: np.ndarray) -> np.ndarray:
        """Deterministic CAV actions (N, a_cav) in [−1, 1] of observations (N, d_cav)."""
        import torch

        with torch.no_grad():
            return self.cav_actor(torch.from_numpy(np.ascontiguousarray(cav_obs, np.float32))).numpy()

    def act_requests(self, cav_obs: np.ndarray) -> np.ndarray:
        """Deterministic request residuals (N, C) in [−1, 1] of CAV observations (N, d_cav) (MODEL 14.4)."""
        import torch

        if self.req_actor is None:
            return np.zeros((cav_obs.shape[0], self.layout["n_candidates"]), np.float32)
        with torch.no_grad():
            return self.req_actor(torch.from_numpy(np.ascontiguousarray(cav_obs, np.float32))).numpy()

    def act_rsu(self, rsu_obs: np.ndarray) -> np.ndarray:
        """Deterministic RSU actions (R, a_rsu) in [−1, 1] of observations (R, d_rsu)."""
        import torch

        if not rsu_obs.shape[0]:
            return np.zeros((0, self.layout["rsu_act_dim"]), np.float32)
        with torch.no_grad():
            return self.rsu_actor(torch.from_numpy(np.ascontiguousarray(rsu_obs, np.float32))).numpy()


def save_policy(path: str | Path, layout: Any, hidden: Sequence[int], cav_heads: list[dict], rsu_heads: list[dict],
                action: dict[str, Any], obs_norm: dict | None = None, meta: dict | None = None,
                req_heads: list[dict] | None = None) -> Path:
    """Write a v3 checkpoint atomically (a ``.tmp`` file renamed into place). ``action``: :func:`action_settings`
    (with the :data:`REQUEST_KEYS` when ``req_heads``, the request learner's actor, is given)."""
    import torch

    missing = [k for k in ACTION_KEYS if k not in action]
    if missing:
        raise ValueError(f"action settings: missing {missing}")
    if action["cav_action"] not in ACTION_MODES:
        raise ValueError(f"cav_action: expected one of {ACTION_MODES}, got {action['cav_action']!r}")
    saved = {k: action[k] for k in ACTION_KEYS}
    if req_heads:
        saved.update({k: action.get(k, v) for k, v in REQUEST_KEYS.items()})
    data = {"format": FORMAT, "layout": {k: int(getattr(layout, k)) for k in LAYOUT_KEYS}, "action": saved,
            "cav_actor": {"hidden": list(hidden), "heads": list(cav_heads)},
            "rsu_actor": {"hidden": list(hidden), "heads": list(rsu_heads)}, "obs_norm": obs_norm, "meta": meta or {}}
    if req_heads:
        data["req_actor"] = {"hidden": list(hidden), "heads": list(req_heads)}
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(data, tmp)
    tmp.replace(path)
    return path


def random_checkpoint(path: str | Path, layout: Any, hidden: Sequence[int] = (64, 64), seed: int = 0,
                      agents: Any = None, zero: bool = False) -> Path:
    """A checkpoint of randomly initialised actors (``zero``: with their last layer at zero, i.e. untrained residual
    actors, which drive exactly like their base) for tests and smoke runs. ``agents``: the ``AgentsConfig`` whose
    :data:`ACTION_KEYS` it records (default: the defaults)."""
    import torch

    from isac_cosim.config import AgentsConfig

    torch.manual_seed(seed)
    agents = agents or AgentsConfig()
    cav = mlp(layout.cav_obs_dim, layout.cav_act_dim, list(hidden))
    rsu = mlp(layout.rsu_obs_dim, layout.rsu_act_dim, list(hidden))
    nets = [cav, rsu]
    req = None
    if agents.request_learner != "none":
        req = mlp(layout.cav_obs_dim, layout.n_candidates, list(hidden))
        nets.append(req)
    if zero:
        for net in nets:
            with torch.no_grad():
                net[-2].weight.zero_()
                net[-2].bias.zero_()
    action = {**action_settings(agents), **{k: getattr(agents, k) for k in REQUEST_KEYS}}
    return save_policy(path, layout, list(hidden), [cav.state_dict()], [rsu.state_dict()], action, None,
                       {"kind": "random", "seed": seed, "zero": zero}, [req.state_dict()] if req is not None else None)


def _heads(data: dict, group: str, in_dim: int, out_dim: int) -> list:
    actor = data[group]
    hidden = [int(h) for h in actor["hidden"]]
    nets = []
    for state in list(actor["heads"]):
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
    """Read a ``policy-v3`` checkpoint (module docstring) into a :class:`Checkpoint`; its actors run on CPU.
    Raises a one-line UserError for a missing, foreign, old (v1, v2) or damaged file."""
    import torch

    p = Path(path)
    if not p.is_file():
        raise UserError(f"{p}: checkpoint not found")
    try:
        data = torch.load(p, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a non-checkpoint file
        raise UserError(f"{p}: not a readable checkpoint ({type(exc).__name__})") from None
    version = data.get("format") if isinstance(data, dict) else None
    if version in OLD_FORMATS:
        raise UserError(f"{p}: checkpoint format {version!r} is from before the shielded residual of MODEL 14 "
                        f"(unshielded actions with learned request scores) and is no longer supported; expected "
                        f"{FORMAT!r}: train again with isac-cosim train")
    if version != FORMAT:
        raise UserError(f"{p}: not an isac-cosim policy checkpoint (expected format {FORMAT!r})")
    try:
        layout = {k: int(data["layout"][k]) for k in LAYOUT_KEYS}
        norm = data.get("obs_norm")
        actors = []
        for group, in_key, out_key, norm_key in (("cav_actor", "cav_obs_dim", "cav_act_dim", "cav"),
                                                 ("rsu_actor", "rsu_obs_dim", "rsu_act_dim", "rsu")):
            heads = _heads(data, group, layout[in_key], layout[out_key])
            stats = norm.get(norm_key) if norm else None
            loc = scale = None
            if stats is not None:
                loc, scale = stats["loc"].float(), stats["scale"].float()
                if loc.shape != (layout[in_key],) or scale.shape != (layout[in_key],):
                    raise KeyError(f"obs_norm.{norm_key} has shape {tuple(loc.shape)}, expected ({layout[in_key]},)")
            actors.append(_Actor(heads, loc, scale))
        action = {k: data["action"][k] for k in ACTION_KEYS}
        if action["cav_action"] not in ACTION_MODES:
            raise KeyError(f"cav_action {action['cav_action']!r} is not one of {ACTION_MODES}")
        req_actor = None
        if "req_actor" in data:
            action.update({k: data["action"].get(k, v) for k, v in REQUEST_KEYS.items()})
            req_actor = _Actor(_heads(data, "req_actor", layout["cav_obs_dim"], layout["n_candidates"]),
                               actors[0].loc, actors[0].scale)
    except (KeyError, TypeError, RuntimeError, ValueError, AttributeError) as exc:
        raise UserError(f"{p}: damaged checkpoint ({str(exc).splitlines()[0][:120]})") from None
    return Checkpoint(p, layout, actors[0], actors[1], dict(data.get("meta", {})), action, req_actor)


class CheckpointPolicy(ActorPolicy):
    """A trained policy as a plain :class:`~isac_cosim.sim.types.Policy` (``env/policy.py``): its actors on the
    environment's observations, residuals on its base policy (:attr:`Checkpoint.base_policy`), with the action
    settings it was trained with (``config``: :meth:`Checkpoint.apply_action_mode`). Built by
    ``agents.policy.make_policy("ckpt:PATH", config, run=run)``."""

    def __init__(self, checkpoint: Checkpoint, base: Policy, config: Config, n_cav_slots: int | None,
                 request_base: Policy | None = None) -> None:
        """``request_base``: with a request actor, the baseline ``agents.request_base`` when it is not ``base``
        (``agents.policy.make_request_base``)."""
        super().__init__(f"ckpt:{checkpoint.path}", base, config, checkpoint.act_cav, checkpoint.act_rsu,
                         n_cav_slots, checkpoint.act_requests if checkpoint.req_actor is not None else None,
                         request_base)
        self.checkpoint = checkpoint
