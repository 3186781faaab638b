"""The array core of the RL environments: one :class:`isac_cosim.sim.loop.CoSimulation` driven phase by phase, with
external actions.

Both the PettingZoo ``ParallelEnv`` (``env/pettingzoo.py``) and the TorchRL ``EnvBase`` (``env/torchrl.py``) are thin
adapters over :class:`EnvCore`. It composes

* the agents' side (``env/agent_state.py``): the agent pool (``env/pool.py``), the observations (``env/features.py``)
  and the decoding of the actions (``env/actions.py``), which the learned policy of ``env/policy.py`` shares, so a
  checkpoint sees in a plain co-simulation exactly the observations it was trained on;
* the rewards (``env/rewards.py``).

Time. One ``step`` is one short-term slot δ. On the first short-term slot of a long-term slot (phase ``long``)
the CAVs' (u, α) part of the action is applied for the whole slot Δ; on the others (phase ``short``) it is
ignored. The phase is in every observation (entries ``phase_long`` and ``slot_fraction``) and in the info of
every agent (``info["phase"]``), so a trainer can keep separate long- and short-term buffers.

Agents. ``cav_0 … cav_{N−1}`` are slots bound to SUMO ids when CAVs depart (in order of departure) and released
for good when they arrive; ``rsu_0 … rsu_{R−1}`` are always present. N is ``agents.n_cav_slots`` or, if null,
an upper estimate of the CAVs departing before the episode ends (:func:`estimate_cav_slots`). CAVs that find no
free slot are driven by the heuristic CTH controller and make no requests (``info["unbound_cavs"]``).

Base policy (MODEL 14.2). A learned policy rides on a heuristic baseline (``agents.base_policy``, passed in as a
:class:`~isac_cosim.sim.types.Policy`; without one, :class:`OnboardController`, which is the ``none`` baseline):
its controller drives, its requests, V2X subscriptions and radio plan are used, and the actions are residuals on
them, so a zero action reproduces that baseline exactly (step-0 identity).

Actions (float32 ``Box(−1, 1)``; values outside are clipped and counted in ``info["clipped"]``): CAV (2,) and RSU
(2·S,), residuals on the base's decisions, see ``env/actions.py``. Applied on the ``long`` phase; ignored on the
others. What was executed, in action units, is :attr:`EnvCore.cav_executed` (what a replay buffer stores). With
``agents.request_learner`` ≠ none a third action, the request residuals (N, C) on the priority of
``agents.request_base``, is read on the ``long`` phase and used in the slot's T short-term slots; its reward, the
decision improvement at the next decision (MODEL 14.4), is ``StepResult.request_reward`` (``env/requests.py``).

Observations (float32; the table of named features with their scales and ranges is ``env/features.py``, listed
in ``docs/observations.md``; :func:`cav_feature_names`, :func:`rsu_feature_names`):

* CAV: own state and its spacing/velocity errors from its own view; the base controller's command u_ctrl, its
  emergency flag and the shield's current bound on Δ (as a share of Δ⁺); its leader estimate with uncertainty and
  source; the compact augmented state (MODEL 8: the VoI-selected candidates, ordered by VoI, from what the CAV
  knows of them, masked when empty); the candidate set (validity, distance, ahead, age of information, VoI).
* RSU: for each of its S observed vehicles the predicted direction cosine, distance, role, last SINR and RUs.

Rewards (``env/rewards.py``; weights ``agents.reward``). CAV: one reward per long-term transition, computed on the
truth at τ + 1 after SUMO has executed the action of τ (MODEL 14.1), returned on the step that closes the
long-term slot (0 on the others). A CAV in a collision in that step is terminated for that transition; a CAV that
leaves the network is truncated (``StepResult.cav_left``: it has no state at τ + 1, so no transition is formed).
RSU: every short-term slot, from that slot's radio outcome.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control.controller import heuristic_controls
from isac_cosim.control.planning import default_radio_plan
from isac_cosim.env.actions import CAV_ACTION_DIM, RSU_ACTION_DIM, ResidualActivity, as_actions
from isac_cosim.env.agent_state import AgentState
from isac_cosim.env.features import (
    CANDIDATE_FEATURES,
    COMPACT_FEATURES,
    LEADER_FEATURES,
    OWN_FEATURES,
    RSU_SLOT_FEATURES,
    cav_feature_names,
    rsu_feature_names,
    voi_feature,
)
from isac_cosim.env.pool import SERVED_SLOTS
from isac_cosim.env.requests import RequestLearning
from isac_cosim.env.rewards import TERMS, rsu_rewards, transition_rewards
from isac_cosim.errors import UserError
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.sim.records import ShortSlotRecord
from isac_cosim.sim.state import LongSlotState
from isac_cosim.sim.types import (
    SOURCE_ISAC,
    SOURCE_ONBOARD,
    SOURCE_V2X,
    Controls,
    LongTermView,
    Policy,
    RadioPlan,
    ShortTermView,
)
from isac_cosim.traffic.setup import PreparedRun, expected_cav_departures, make_backend, prepare


def layout_dims(config: Config) -> dict[str, int]:
    """The observation/action sizes a configuration gives (what a checkpoint must match)."""
    c, k = config.agents.n_candidates, config.voi.n_slots
    return {"cav_obs_dim": len(cav_feature_names(k, c)), "cav_act_dim": CAV_ACTION_DIM,
            "rsu_obs_dim": len(rsu_feature_names()), "rsu_act_dim": RSU_ACTION_DIM, "n_candidates": c,
            "n_slots": k}


@dataclass(frozen=True)
class Layout:
    """Sizes of the agent groups and of their vectors."""

    n_cav: int
    n_rsu: int
    n_candidates: int
    n_slots: int
    cav_obs_dim: int
    cav_act_dim: int
    rsu_obs_dim: int
    rsu_act_dim: int


@dataclass
class StepResult:
    """What one short-term step returned, arrays over the N CAV slots and R RSUs.

    cav_reward:      (N,) the long-term transition's reward (MODEL 14.1), nonzero only on the step that closes the
                     long-term slot
    reward_terms:    (N, 4) its weighted terms, columns :data:`isac_cosim.env.rewards.TERMS`
    rsu_reward:      (R,) this slot's RSU rewards
    cav_terminated:  (N,) a collision in the step τ → τ + 1 ended this transition (no bootstrap)
    cav_left:        (N,) the CAV left the network in the step (truncated: no transition is formed)
    truncated:       the episode ended
    phase_long:      this step was the first short-term slot of a long-term slot
    clipped:         action entries outside [−1, 1]
    closes_long:     this step closed a long-term slot (the CAV rewards are set)
    request_reward:  (N,) the request learner's reward of the long-term slot that this step closed (MODEL 14.4,
                     ``env/requests.py``), with ``agents.request_learner`` ≠ none; else None
    request_items:   (N,) the ISAC reports delivered to each CAV slot in that long-term slot; else None
    """

    cav_reward: np.ndarray
    reward_terms: np.ndarray
    rsu_reward: np.ndarray
    cav_terminated: np.ndarray
    cav_left: np.ndarray
    truncated: bool
    phase_long: bool
    clipped: int
    closes_long: bool = False
    request_reward: np.ndarray | None = None
    request_items: np.ndarray | None = None


def estimate_cav_slots(run: PreparedRun) -> int:
    """An upper estimate of the CAVs that depart before the episode ends (warm-up included), from the demand."""
    return max(1, int(np.ceil(1.1 * expected_cav_departures(run))) + 4)


class OnboardController:
    """The default base policy: the MODEL 7.4 controller on the CAV's own knowledge, no requests, no V2X, the
    default radio plan (the ``none`` baseline of MODEL 12; ``agents/baselines.py`` holds the others)."""

    name = "none"

    def reset(self, seed: int) -> None:
        pass

    def __init__(self, config: Config) -> None:
        self.config = config

    def long_term(self, view: LongTermView) -> Controls:
        u, alpha, emergency = heuristic_controls(view, self.config)
        return Controls(u, alpha, None, emergency)

    def requests(self, view: ShortTermView) -> np.ndarray:
        return np.zeros(view.candidates.rows.shape, bool)

    def radio_plan(self, view: ShortTermView, requests: np.ndarray) -> RadioPlan:
        return default_radio_plan(view, requests)


class EnvCore:
    """See the module docstring. Arrays only; no RL library types.

    The agents' arrays (``cav_obs``, ``rsu_obs``, ``cav_alive``, ``cav_done``, ``cav_pos_m``, ``cav_executed``,
    ``cav_risky``, ``cav_clipped``) are those of :attr:`agents` (``env/agent_state.py``), renewed by :meth:`reset`."""

    def __init__(self, scenario: str | Path, config: Config | None = None, *, route_files: Sequence[str] | None = None,
                 duration_s: float | None = None, n_cav_slots: int | None = None, isolate: bool | None = None,
                 observers: Sequence = (), base_policy: Policy | None = None, request_base: Policy | None = None):
        """``base_policy``: the baseline the actions are residuals on (``agents.policy.make_policy(
        config.agents.base_policy, config)``); None: :class:`OnboardController`, which requires
        ``agents.base_policy: none`` (the environment layer cannot build the other baselines).
        ``request_base``: with ``agents.request_learner`` ≠ none, the baseline ``agents.request_base`` whose
        priority the request action is a residual on (``agents.policy.make_request_base``); None: the base policy,
        which must then be that baseline (``env/requests.py``)."""
        self.config = config or Config()
        self.observers = list(observers)
        if base_policy is None:
            if self.config.agents.base_policy != "none":
                raise UserError(f"agents.base_policy = {self.config.agents.base_policy!r}: pass the policy object "
                                "(base_policy=agents.policy.make_policy(name, config)); only 'none' is built in")
            base_policy = OnboardController(self.config)
        self.base = base_policy
        self.requests = RequestLearning.of(self.config, base_policy, request_base)
        """The request learner's action and reward (MODEL 14.4), None with ``agents.request_learner: none``."""
        self.run = prepare(scenario, self.config, route_files, duration_s=duration_s)
        if self.run.duration_s is None:
            raise UserError(f"{self.run.scenario.sumocfg}: the environment needs an episode length: set "
                            "time.duration_s or an <end> in the .sumocfg")
        self._duration_s: float = self.run.duration_s
        self.isolate = isolate
        cfg = self.config
        self.n_short = cfg.time.short_slots
        n_cav = n_cav_slots or cfg.agents.n_cav_slots or estimate_cav_slots(self.run)
        self.layout = Layout(n_cav=n_cav, n_rsu=len(self.run.rsus), **layout_dims(cfg))
        self.sim: CoSimulation | None = None
        self._episode = 0
        self._seed = cfg.seed
        self._new_agents()
        self.clipped_total = 0
        self.t = 0
        self.view: LongTermView | None = None
        self.finished = True

    def _new_agents(self) -> None:
        """A fresh :class:`AgentState` for :attr:`layout`, its arrays bound to this core's attributes."""
        lay = self.layout
        agents = AgentState(lay.n_cav, lay.n_rsu, self.config)
        self.agents = agents
        self.cav_obs, self.rsu_obs, self.cav_pos_m = agents.cav_obs, agents.rsu_obs, agents.cav_pos_m
        self.cav_alive, self.cav_done = agents.slots.alive, agents.slots.done
        self.cav_executed, self.cav_risky, self.cav_clipped = agents.cav_executed, agents.cav_risky, agents.cav_clipped

    @property
    def slot_vehicle(self) -> list[str | None]:
        """The SUMO id bound to each CAV slot (None: never bound)."""
        return self.agents.slots.vehicle

    @property
    def slot_of(self) -> dict[str, int]:
        """SUMO id → CAV slot of every CAV bound in this episode (slots are not reused)."""
        return self.agents.slots.slot_of

    @property
    def unbound(self) -> int:
        """CAVs of the current long-term slot without a slot."""
        return self.agents.slots.unbound

    @property
    def activity(self) -> ResidualActivity:
        """The residual's activity counters of this episode (MODEL 14.6, ``env/actions.py``)."""
        return self.agents.activity

    # ------------------------------------------------------------------------------------------ lifecycle
    def reset(self, seed: int | None = None) -> None:
        """Start an episode (SUMO warm-up included). ``seed`` None: the config seed, then +1 per episode."""
        self.close()
        if seed is None:
            seed = self.config.seed + self._episode
        self._seed = int(seed)
        self._episode += 1
        cfg = self.config
        run = replace(self.run, config=replace(cfg, seed=self._seed))
        backend = self._make_backend(run)
        self.sim = CoSimulation(backend, self.run.rsus, run.config, self.base, self.observers,
                                road_map=self._road_map(), spacing_voi=True)  # the observations carry it
        self._finalizer = weakref.finalize(self, backend.close)
        self.sim.stop_when_empty = False  # an episode has a fixed length; empty slots count as steps
        self.sim.start()
        self._new_agents()
        if self.requests is not None:
            self.requests.reset(self.sim.policy is not self.requests.base, self._seed)
        self.t = 0
        self._n_steps_total = int(round(self._duration_s / self.sim.long_slot_s)) * self.n_short
        self._steps = 0
        self.view = view = self.sim.prepare_long()
        self.finished = view is None
        if view is not None:
            self._open_long(view)
        self._short_features()

    def close(self) -> None:
        """Close the episode's traffic backend (SUMO); a no-op when none runs. :meth:`reset` starts a new one."""
        if self.sim is not None:
            self.sim.backend.close()
            self.sim = None

    def _make_backend(self, run: PreparedRun):
        """The traffic backend of an episode (libsumo; tests substitute ``traffic/fake.py``'s)."""
        return make_backend(run, isolate=self.isolate)

    def _road_map(self):
        return self.run.scenario.road_map

    def _open_long(self, view: LongTermView) -> None:
        """Start long-term slot τ: ask the base policy for its controls (as ``CoSimulation.step`` does, before any
        request); the agents bind CAVs, take the shield's bounds and write the observation's long-term part."""
        self.agents.open_long(view, self.base.long_term(view))
        if self.requests is not None:
            self.requests.open_long(view)

    # ------------------------------------------------------------------------------------------ step
    def step(self, cav_action: np.ndarray, rsu_action: np.ndarray, request_action: np.ndarray | None = None
             ) -> StepResult:
        """Advance one short-term slot. Actions: (N, 2) and (R, 2·S), float, nominally in [−1, 1]; with
        ``agents.request_learner`` ≠ none also the request residuals (N, C) (None: zeros), used on the ``long``
        phase for the whole long-term slot (``env/requests.py``)."""
        lay = self.layout
        cav_action = as_actions("cav", cav_action, (lay.n_cav, lay.cav_act_dim))
        rsu_action = as_actions("rsu", rsu_action, (lay.n_rsu, lay.rsu_act_dim))
        clipped = int(np.count_nonzero(np.abs(cav_action[self.cav_alive]) > 1.0)
                      + np.count_nonzero(np.abs(rsu_action) > 1.0))
        cav_action = np.clip(cav_action, -1.0, 1.0)
        rsu_action = np.clip(rsu_action, -1.0, 1.0)
        self.clipped_total += clipped
        sim = self.sim
        cav_reward = np.zeros(lay.n_cav, np.float32)
        terms = np.zeros((lay.n_cav, len(TERMS)), np.float32)
        terminated = np.zeros(lay.n_cav, bool)
        left = np.zeros(lay.n_cav, bool)
        if self.finished or sim is None:
            return StepResult(cav_reward, terms, np.zeros(lay.n_rsu, np.float32), terminated, left, True, False,
                              clipped)
        view = self.view
        if view is None:
            raise RuntimeError("no long-term slot is open although the episode runs: call reset() first")
        agents = self.agents
        phase_long = self.t == 0
        learner = self.requests
        if phase_long:
            sim.commit_long(agents.cav_command(view, cav_action))
            if learner is not None:
                n_clip = learner.set_action(request_action, agents.slot_of_view, lay.n_cav)
                clipped += n_clip
                self.clipped_total += n_clip
        short = sim.prepare_short(self.t)
        base = self.base
        requests = base.requests(short) if learner is None else learner.requests(short, sim)
        plan = base.radio_plan(short, np.asarray(requests, bool) & (short.candidates.rows >= 0))
        record = sim.commit_short(requests, agents.radio_plan(plan, short, rsu_action))
        if learner is not None:
            learner.after_short(short, record, sim)
        rsu_reward = self._rsu_rewards(sim, record).astype(np.float32)
        self._steps += 1
        self.t += 1
        closes = self.t == self.n_short
        request_reward = request_items = None
        if closes:
            self.t = 0
            sim.finish_long()
            snap = sim.snapshot
            if snap is None:
                raise RuntimeError("finish_long() left no traffic snapshot")
            acted = agents.slot_of_view >= 0
            slots = agents.slot_of_view[acted]
            here, hit, r = transition_rewards(snap, np.asarray(view.cav_ids, dtype=object)[acted].tolist(),
                                              self.config)
            cav_reward[slots[here]] = r.total
            terms[slots[here]] = r.matrix
            terminated[slots[here]] = hit
            left[slots[~here]] = True
            agents.release(snap.events.arrived)
            self.view = next_view = sim.prepare_long() if self._steps < self._n_steps_total else None
            if learner is not None:
                request_reward, request_items = learner.close_long(
                    sim, next_view, np.asarray(view.cav_ids, dtype=object)[acted].tolist(), slots, lay.n_cav)
            if next_view is None:
                self.finished = True
            else:
                self._open_long(next_view)
        truncated = self.finished or self._steps >= self._n_steps_total
        if truncated:
            self.finished = True
        self._short_features()
        return StepResult(cav_reward, terms, rsu_reward, terminated, left, truncated, phase_long, clipped, closes,
                          request_reward, request_items)

    def heuristic_cav_action(self) -> np.ndarray:
        """The CAV actions (N, 2) that reproduce the base policy: zeros with ``agents.cav_action: residual``; with
        ``direct``, the base controller's (u, α) in action units. A reference for trainers and for
        ``scripts/bench_env.py``."""
        if self.view is None or self.finished:
            return np.zeros((self.layout.n_cav, self.layout.cav_act_dim), np.float32)
        return self.agents.heuristic_cav_action()

    # ------------------------------------------------------------------------------------------ rewards
    def _rsu_rewards(self, sim: CoSimulation, rec: ShortSlotRecord) -> np.ndarray:
        """(R,) the RSU rewards of the slot ``rec`` (what ``sim.commit_short`` returned); the agents remember what
        each RSU served (its next observation and action)."""
        state = _long_state(sim)
        out = rsu_rewards(rec.outcome, rec.failed_cav_rows, state.clusters, self.layout.n_rsu, self.config)
        self.agents.remember(rec, state.vehicle_index)
        return out

    # ------------------------------------------------------------------------------------------ observations
    def _short_features(self) -> None:
        """Update the per-slot entries of the observations (last rate, pending items, phase, the RSUs'); the rest
        was written at the start of the long-term slot by :meth:`AgentState.open_long`."""
        if self.view is None or self.sim is None:
            self.agents.idle_rsu(self.t)
            return
        view, sim, t = self.view, self.sim, self.t
        state = _long_state(sim)
        pending = state.broadcasts.count if state.broadcasts is not None else np.zeros(len(view.cav_ids))
        self.agents.slot_cav(t, state.rate_bps[view.cav_rows], pending)
        snap = view.snapshot
        elapsed = t * sim.short_slot_s
        pos = state.antenna_at(elapsed)
        self.agents.slot_rsu(t, lambda rows: sim.predicted_position(snap, pos, rows, elapsed), snap.is_cav,
                             sim.rsu_pos_m, sim.rsu_axis)


def _long_state(sim: CoSimulation) -> LongSlotState:
    """The co-simulation's current long-term slot state (RuntimeError outside a long-term slot)."""
    if sim.long_state is None:
        raise RuntimeError("no long-term slot is open: call reset() first")
    return sim.long_state


__all__ = ["CANDIDATE_FEATURES", "CAV_ACTION_DIM", "COMPACT_FEATURES", "EnvCore", "LEADER_FEATURES", "Layout",
           "OWN_FEATURES", "OnboardController", "RSU_SLOT_FEATURES", "ResidualActivity", "SERVED_SLOTS",
           "SOURCE_ISAC", "SOURCE_ONBOARD", "SOURCE_V2X", "StepResult", "cav_feature_names", "estimate_cav_slots",
           "layout_dims", "rsu_feature_names", "voi_feature"]
