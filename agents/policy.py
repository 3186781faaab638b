"""The Policy protocol shared by learned and heuristic policies (ARCHITECTURE agents/policy.py).

A policy answers three questions of :class:`isac_cosim.sim.loop.CoSimulation` (MODEL 1):

* ``long_term(view) -> Controls``: acceleration u and steering α per CAV for the long-term slot, and which
  candidate CAV broadcasts each CAV subscribes to;
* ``requests(view) -> (n_cav, C) bool``: the sensing requests β of the short-term slot;
* ``radio_plan(view, requests) -> RadioPlan``: RU demand per vehicle, scheduler weights and beams.

The data types live in :mod:`isac_cosim.sim.types` (the simulator must not import ``agents``); they are
re-exported here for policy authors. :func:`make_policy` builds a policy by name.
"""

from __future__ import annotations

from types import SimpleNamespace

from agents.baselines import BASELINES
from isac_cosim.config import Config
from isac_cosim.env.core import estimate_cav_slots, layout_dims
from isac_cosim.errors import UserError
from isac_cosim.sim.types import Candidates, Controls, LeaderView, LongTermView, Policy, RadioPlan, ShortTermView
from isac_cosim.traffic.setup import PreparedRun

__all__ = ["Candidates", "Controls", "LeaderView", "LongTermView", "Policy", "RadioPlan", "ShortTermView",
           "make_base_policy", "make_policy", "make_request_base", "policy_names"]


def policy_names() -> list[str]:
    """The names of the built-in baselines (MODEL 12), sorted; ``make_policy`` also takes ``ckpt:PATH``."""
    return sorted(BASELINES)


def make_policy(name: str, config: Config, *, run: PreparedRun | None = None) -> Policy:
    """A policy by name: a baseline of MODEL 12 (``none``, ``nearest``, ...) or ``ckpt:PATH`` (a trained agent).

    A checkpoint's policy rides on the base policy and with the action settings it was trained with
    (:meth:`~agents.checkpoint.Checkpoint.apply_action_mode`), and sizes its CAV slots as the environment does
    (``agents.n_cav_slots``, else the estimate from ``run``'s demand; without either it can be built, not run).
    Checkpoints need torch (about a second to import), so ``agents.checkpoint`` is imported only for them."""
    if name.startswith("ckpt:"):
        from agents.checkpoint import CheckpointPolicy, load_checkpoint

        checkpoint = load_checkpoint(name[len("ckpt:"):])
        checkpoint.check_layout(SimpleNamespace(**layout_dims(config)))
        meaning = checkpoint.apply_action_mode(config)
        n_slots = config.agents.n_cav_slots or (estimate_cav_slots(run) if run is not None else None)
        return CheckpointPolicy(checkpoint, make_base_policy(meaning), meaning, n_slots, make_request_base(meaning))
    try:
        cls = BASELINES[name]
    except KeyError:
        known = ", ".join(sorted(BASELINES))
        raise UserError(f"unknown policy {name!r}: expected one of {known} or ckpt:PATH") from None
    return cls(config)


def make_base_policy(config: Config) -> Policy:
    """The baseline a learned policy rides on (``agents.base_policy``, MODEL 14.2), built from ``config``."""
    name = config.agents.base_policy
    if name not in BASELINES:
        known = ", ".join(sorted(BASELINES))
        raise UserError(f"agents.base_policy: expected one of {known}, got {name!r}")
    return BASELINES[name](config)


def make_request_base(config: Config) -> Policy | None:
    """The baseline whose priority the request learner's residual acts on (``agents.request_base``, MODEL 14.4), built
    from ``config``; None where there is no request learner or where it is the base policy itself (``EnvCore`` then
    uses that one)."""
    agents = config.agents
    if agents.request_learner == "none" or agents.request_base == agents.base_policy:
        return None
    return BASELINES[agents.request_base](config)
