"""A learned policy as a plain :class:`~isac_cosim.sim.types.Policy`: actors on the environment's observations,
residuals on a base policy (MODEL 14.2, 14.5).

:class:`ActorPolicy` answers the co-simulation's questions as :class:`~isac_cosim.env.core.EnvCore` would with the
actors driving it, through the same :class:`~isac_cosim.env.agent_state.AgentState`:

* ``long_term(view)``: releases the slots of the CAVs that arrived, binds the new ones, asks the base for its
  controls, encodes the CAV observations of short-term slot 0 (``env/features.py``) and applies the CAV actor's
  actions as the shielded residual on the base's controls;
* ``requests(view)``: the base's requests, or, with a request actor (MODEL 14.4), the requests of its residuals on
  the priority of ``agents.request_base`` (computed once per long-term slot from the observation of short-term slot
  0, as the environment's request learner acts; ``env/requests.py``); and the CAV observations' per-slot entries,
  which only a CAV actor acting on every slot would read (the CAV actions are applied once per long-term slot);
* ``radio_plan(view, requests)``: the base's plan with the RSU actor's residuals, on the RSU observations of the
  slot;
* as an :class:`~isac_cosim.sim.records.Observer` (``CoSimulation`` tells a policy that is one every record), it
  remembers what each RSU served in the slot (the next RSU observation and action slots).

Everything it reads is a view or a record of what the radio delivered, never the truth (MODEL 7.3). A zero actor
is its base exactly. The actors are callables on float32 observation arrays ((N, d_cav) → (N, 2); (R, d_rsu) →
(R, 2·S)), e.g. a checkpoint's (``agents/checkpoint.py``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from isac_cosim.config import Config
from isac_cosim.env.actions import CAV_ACTION_DIM, RSU_ACTION_DIM, ResidualActivity, as_actions
from isac_cosim.env.agent_state import AgentState
from isac_cosim.env.requests import RequestLearning
from isac_cosim.errors import UserError
from isac_cosim.sim.records import LongSlotRecord, ShortSlotRecord
from isac_cosim.sim.types import Controls, LongTermView, Policy, RadioPlan, ShortTermView

Actor = Callable[[np.ndarray], np.ndarray]


class ActorPolicy:
    """See the module docstring. ``config`` gives the actions their meaning (``agents.*``: MODEL 14.2) and the
    observation's layout; ``n_cav_slots`` is the environment's N (the CAV actor sees the (N, d) observation matrix
    the environment would give it)."""

    spacing_voi = True
    """The observations carry the spacing VoI of the candidates (``sim.types.needs_spacing_voi``)."""

    def __init__(self, name: str, base: Policy, config: Config, cav_actor: Actor, rsu_actor: Actor,
                 n_cav_slots: int | None, req_actor: Actor | None = None, request_base: Policy | None = None) -> None:
        self.name = name
        self.base = base
        self.config = config
        self.cav_actor = cav_actor
        self.rsu_actor = rsu_actor
        self.n_cav_slots = n_cav_slots
        """N; None: unknown (the policy can be built, e.g. to check a name, but not run)."""
        self.clipped_total = 0
        """Action entries the actors returned outside [−1, 1] (clipped)."""
        self.agents: AgentState | None = None
        self._vehicle_index = np.zeros(0, np.int64)
        self.req_actor = req_actor
        """The request learner's actor ((N, d_cav) → (N, C)), None: the base's requests."""
        self.requests_of = (RequestLearning.of(config, base, request_base)
                            if req_actor is not None and config.agents.request_learner != "none" else None)

    def reset(self, seed: int) -> None:
        if self.n_cav_slots is None:
            raise UserError(f"policy {self.name}: the number of CAV slots is unknown: set agents.n_cav_slots or "
                            "build the policy for its run (agents.policy.make_policy(name, config, run=run))")
        self.base.reset(seed)
        if self.requests_of is not None:
            self.requests_of.reset(True, seed)
        self.agents = AgentState(self.n_cav_slots, None, self.config)
        self.clipped_total = 0

    def _state(self) -> AgentState:
        if self.agents is None:
            raise RuntimeError(f"policy {self.name}: call reset() first")
        return self.agents

    def long_term(self, view: LongTermView) -> Controls:
        agents = self._state()
        agents.release(view.snapshot.events.arrived)
        agents.open_long(view, self.base.long_term(view))
        self._vehicle_index = view.vehicle_index
        agents.slot_cav(0, view.last_rate_bps[view.cav_rows], np.zeros(view.cav_rows.size))
        action = as_actions("cav", self.cav_actor(agents.cav_obs), (agents.slots.n, CAV_ACTION_DIM))
        self.clipped_total += int(np.count_nonzero(np.abs(action[agents.slots.alive]) > 1.0))
        learner = self.requests_of
        if learner is not None and self.req_actor is not None:
            learner.open_long(view)
            residual = np.where(agents.slots.alive[:, None], self.req_actor(agents.cav_obs), 0.0)
            self.clipped_total += learner.set_action(residual, agents.slot_of_view, agents.slots.n)
        return agents.cav_command(view, np.clip(action, -1.0, 1.0))

    def requests(self, view: ShortTermView) -> np.ndarray:
        agents = self._state()
        agents.ensure_rsus(view.rsu_pos_m.shape[0])
        if view.slot_index > 0:
            agents.slot_cav(view.slot_index, view.last_rate_bps[view.cav_rows], view.pending_items)
        if self.requests_of is not None:
            return self.requests_of.decide(view)
        return self.base.requests(view)

    def radio_plan(self, view: ShortTermView, requests: np.ndarray) -> RadioPlan:
        agents = self._state()
        agents.ensure_rsus(view.rsu_pos_m.shape[0])
        plan = self.base.radio_plan(view, requests)
        agents.slot_rsu(view.slot_index, view.predict_pos, view.snapshot.is_cav, view.rsu_pos_m, view.rsu_axis)
        action = as_actions("rsu", self.rsu_actor(agents.rsu_obs), (agents.n_rsu, RSU_ACTION_DIM))
        self.clipped_total += int(np.count_nonzero(np.abs(action) > 1.0))
        return agents.radio_plan(plan, view, np.clip(action, -1.0, 1.0))

    def on_long_slot(self, record: LongSlotRecord) -> None:
        """Nothing: the long-term record carries nothing the observations need (the slots were bound in
        :meth:`long_term`)."""
        pass

    def on_short_slot(self, record: ShortSlotRecord) -> None:
        """Remember what each RSU served in the slot (its next observation and action slots, ``env/pool.py``)."""
        self._state().remember(record, self._vehicle_index)

    def run_metrics(self) -> dict:
        """What a run reports about the policy (MODEL 14.6): the base it rides on, the action settings, the actions
        clipped and the residual's activity (mean |Δ|, the share of long-term decisions where the shield cut and
        where the emergency rule fired)."""
        agents = self.config.agents
        return {"policy_base": agents.base_policy, "clipped_actions": self.clipped_total,
                "cav_action": agents.cav_action, "residual_up_mps2": agents.residual_up_mps2,
                "residual_down_mps2": agents.residual_down_mps2, "shield": agents.shield,
                **(self.agents.activity if self.agents is not None else ResidualActivity()).summary()}


__all__ = ["Actor", "ActorPolicy"]
