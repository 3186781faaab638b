"""The array core of the RL environments: observations, actions, rewards and the agent pool (paper eq. U-v).

Both the PettingZoo ``ParallelEnv`` (``env/pettingzoo.py``) and the TorchRL ``EnvBase`` (``env/torchrl.py``) are thin
adapters over :class:`EnvCore`, which drives one :class:`isac_cosim.sim.loop.CoSimulation` phase by phase.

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

Actions (float32 ``Box(−1, 1)``; values outside are clipped and counted in ``info["clipped"]``):

* CAV, 2: (a₀, a₁). With ``agents.cav_action: residual`` (default) a₀ is the shielded residual of MODEL 14.2 on the
  base's acceleration (``control/shield.py``: Δ = a₀·Δ⁺ or a₀·Δ⁻, a positive Δ bounded by the RSS shield on the
  CAV's own knowledge, the emergency rule overriding) and a₁ a steering residual on lane keeping, used only with
  ``agents.steer_residual`` (bounded so that the steady offset stays within ``agents.steer_offset_max_m``); with
  ``direct`` (the paper's, unshielded, for comparison only) u ∈ [accel_min, accel_max] and α = a₁·α_max are
  affine maps. Applied on the ``long`` phase; ignored on the others. What was executed, in action units, is
  :attr:`EnvCore.cav_executed` (what a replay buffer stores).
* RSU, 2·S: for each of its S observed vehicles a steering offset a·(1/M) in direction cosine around the base
  plan's direction (angle-MRT) and a per-RU power share 1 + min(a, 0) of P_r/K (a = 0: the base plan exactly).
  The S vehicles are those the RSU served in the previous short-term slot (most RUs first).

Observations (float32; all features scaled to O(1), VoI as bits/10 (:func:`voi_feature`); see
:func:`cav_feature_names`, :func:`rsu_feature_names`):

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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control.controller import heuristic_controls
from isac_cosim.control.planning import default_radio_plan
from isac_cosim.control.shield import ResidualCommand, shield_bound, shielded_command, steer_residual_bound_rad
from isac_cosim.env.rewards import TERMS, cav_rewards, rsu_rewards
from isac_cosim.errors import UserError
from isac_cosim.radio.geometry import distance_and_cosine
from isac_cosim.safety import spacing_error_m
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.sim.types import (SOURCE_ISAC, SOURCE_ONBOARD, SOURCE_V2X, Controls, LongTermView, Policy, RadioPlan,
                                  ShortTermView)
from isac_cosim.traffic.setup import PreparedRun, expected_cav_departures, make_backend, prepare
from isac_cosim.voi import compact_state

SERVED_SLOTS = 8
"""S, vehicles per RSU observation/action."""
CAV_ACTION_DIM = 2
"""(a₀, a₁): the CAV's acceleration residual and steering residual (module docstring)."""

OWN_FEATURES = ("speed", "accel", "lateral_offset", "heading_rel", "free_speed", "spacing_error",
                "velocity_error", "u_ctrl", "emergency", "shield_bound", "last_rate", "pending_items", "phase_long",
                "slot_fraction")
_PER_SLOT = slice(OWN_FEATURES.index("last_rate"), OWN_FEATURES.index("slot_fraction") + 1)
"""CAV observation columns that change every short-term slot: last rate, pending items, phase, slot fraction."""
LEADER_FEATURES = ("known", "gap", "gap_std", "speed", "speed_std", "accel_known", "accel", "age")
COMPACT_FEATURES = ("mask", "along", "lateral", "speed", "age", "voi")
CANDIDATE_FEATURES = ("valid", "distance", "ahead", "age", "voi")
RSU_SLOT_FEATURES = ("mask", "u_pred", "distance", "is_cav", "last_sinr", "rus")


def voi_feature(bits: np.ndarray) -> np.ndarray:
    """VoI in an observation: bits / 10 (NaN, not yet estimated → 0). The MODEL 8 estimator is bounded (a few tens of
    bits at most), so no squashing is needed."""
    return np.nan_to_num(np.asarray(bits, float), nan=0.0, posinf=0.0, neginf=0.0) / 10.0


def cav_feature_names(n_slots: int, n_candidates: int) -> list[str]:
    return (list(OWN_FEATURES) + [f"leader_{f}" for f in LEADER_FEATURES]
            + [f"compact{i}_{f}" for i in range(n_slots) for f in COMPACT_FEATURES]
            + [f"cand{i}_{f}" for i in range(n_candidates) for f in CANDIDATE_FEATURES])


def rsu_feature_names() -> list[str]:
    return [f"served{i}_{f}" for i in range(SERVED_SLOTS) for f in RSU_SLOT_FEATURES] + ["phase_long",
                                                                                         "slot_fraction"]


def layout_dims(config: Config) -> dict[str, int]:
    """The observation/action sizes a configuration gives (what a checkpoint must match)."""
    c, k = config.agents.n_candidates, config.voi.n_slots
    return {"cav_obs_dim": len(cav_feature_names(k, c)), "cav_act_dim": CAV_ACTION_DIM,
            "rsu_obs_dim": len(rsu_feature_names()), "rsu_act_dim": 2 * SERVED_SLOTS, "n_candidates": c,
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


@dataclass
class ResidualActivity:
    """Counters of the residual's activity over a run (MODEL 14.6): long-term CAV decisions of bound slots, the sum
    of |Δ| executed, the decisions where the shield cut a positive Δ and where the emergency rule overrode."""

    decisions: int = 0
    abs_delta_sum_mps2: float = 0.0
    shield_clipped: int = 0
    emergency: int = 0

    def add(self, cmd: ResidualCommand) -> None:
        self.decisions += int(cmd.delta_mps2.size)
        self.abs_delta_sum_mps2 += float(np.abs(cmd.delta_mps2).sum())
        self.shield_clipped += int(np.count_nonzero(cmd.clipped))
        self.emergency += int(np.count_nonzero(cmd.emergency))

    def summary(self) -> dict[str, float | int]:
        n = max(self.decisions, 1)
        return {"residual_decisions": self.decisions, "residual_mean_abs_mps2": self.abs_delta_sum_mps2 / n,
                "shield_clip_rate": self.shield_clipped / n, "emergency_rate": self.emergency / n}


class EnvCore:
    """See the module docstring. Arrays only; no RL library types."""

    def __init__(self, scenario: str | Path, config: Config | None = None, *, route_files: Sequence[str] | None = None,
                 duration_s: float | None = None, n_cav_slots: int | None = None, isolate: bool | None = None,
                 observers: Sequence = (), base_policy: Policy | None = None):
        """``base_policy``: the baseline the actions are residuals on (``agents.policy.make_policy(
        config.agents.base_policy, config)``); None: :class:`OnboardController`, which requires
        ``agents.base_policy: none`` (the environment layer cannot build the other baselines)."""
        self.config = config or Config()
        self.observers = list(observers)
        if base_policy is None:
            if self.config.agents.base_policy != "none":
                raise UserError(f"agents.base_policy = {self.config.agents.base_policy!r}: pass the policy object "
                                "(base_policy=agents.policy.make_policy(name, config)); only 'none' is built in")
            base_policy = OnboardController(self.config)
        self.base = base_policy
        self.run = prepare(scenario, self.config, route_files, duration_s=duration_s)
        if self.run.duration_s is None:
            raise UserError(f"{self.run.scenario.sumocfg}: the environment needs an episode length: set "
                            "time.duration_s or an <end> in the .sumocfg")
        self.isolate = isolate
        cfg = self.config
        self.n_short = cfg.time.short_slots
        n_cav = n_cav_slots or cfg.agents.n_cav_slots or estimate_cav_slots(self.run)
        self.layout = Layout(n_cav=n_cav, n_rsu=len(self.run.rsus), **layout_dims(cfg))
        self.sim: CoSimulation | None = None
        self._episode = 0
        self._seed = cfg.seed
        self.cav_obs = np.zeros((n_cav, self.layout.cav_obs_dim), np.float32)
        self.rsu_obs = np.zeros((self.layout.n_rsu, self.layout.rsu_obs_dim), np.float32)
        self.cav_alive = np.zeros(n_cav, bool)
        self.cav_pos_m = np.zeros((n_cav, 2), np.float32)
        """(N, 2) position of each bound CAV slot at the start of the long-term slot (0 for free slots). For
        centralised critics that pick each agent's nearest neighbours during training; never an actor input."""
        self.cav_done = np.zeros(n_cav, bool)
        """(N,) the slot's vehicle has left the network (the slot is released for good)."""
        self.cav_executed = np.zeros((n_cav, CAV_ACTION_DIM), np.float32)
        """(N, 2) the CAV actions executed in the current long-term slot, in action units (the shielded residual;
        0 where the emergency rule overrode), set on the ``long`` phase."""
        self.cav_risky = np.zeros(n_cav, bool)
        """(N,) the emergency rule fired in the current long-term slot (a transition for the rare replay stratum)."""
        self.cav_clipped = np.zeros(n_cav, bool)
        """(N,) the shield cut the residual in the current long-term slot."""
        self.slot_vehicle: list[str | None] = [None] * n_cav
        self.clipped_total = 0
        self.activity = ResidualActivity()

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
        n = self.layout.n_cav
        self.slot_vehicle = [None] * n
        self.slot_of: dict[str, int] = {}
        self._next_slot = 0
        self.cav_alive[:] = False
        self.cav_done[:] = False
        self.cav_obs[:] = 0.0
        self.cav_pos_m[:] = 0.0
        self.cav_executed[:] = 0.0
        self.cav_risky[:] = False
        self.cav_clipped[:] = False
        self.rsu_obs[:] = 0.0
        self.t = 0
        self.unbound = 0
        self.activity = ResidualActivity()
        self._served = _Served.empty()
        self._n_steps_total = int(round(self.run.duration_s / self.sim.long_slot_s)) * self.n_short
        self._steps = 0
        self.view = self.sim.prepare_long()
        self.finished = self.view is None
        if not self.finished:
            self._open_long(self.view)
        self._short_features()

    def close(self) -> None:
        if self.sim is not None:
            self.sim.backend.close()
            self.sim = None

    def _make_backend(self, run: PreparedRun):  # noqa: ANN202 - TrafficBackend
        """The traffic backend of an episode (libsumo; tests substitute ``traffic/fake.py``'s)."""
        return make_backend(run, isolate=self.isolate)

    def _road_map(self):  # noqa: ANN202 - RoadMap | None
        return self.run.scenario.road_map

    # ------------------------------------------------------------------------------------------ slots
    def _bind(self, view: LongTermView) -> np.ndarray:
        """Bind newly seen CAVs to free slots (never reused within an episode); returns the new slots."""
        new = []
        for vid in view.cav_ids:
            if vid not in self.slot_of and self._next_slot < self.layout.n_cav:
                slot = self._next_slot
                self._next_slot += 1
                self.slot_of[vid] = slot
                self.slot_vehicle[slot] = vid
                self.cav_alive[slot] = True
                new.append(slot)
        self._cav_slot = np.array([self.slot_of.get(v, -1) for v in view.cav_ids], np.int64)
        self.unbound = int(np.count_nonzero(self._cav_slot < 0))
        return np.asarray(new, np.int64)

    def _release(self, arrived: Sequence[str]) -> np.ndarray:
        gone = [self.slot_of[v] for v in arrived if v in self.slot_of and self.cav_alive[self.slot_of[v]]]
        slots = np.asarray(gone, np.int64)
        self.cav_alive[slots] = False
        self.cav_done[slots] = True
        self.cav_obs[slots] = 0.0
        self.cav_pos_m[slots] = 0.0
        return slots

    def _open_long(self, view: LongTermView) -> None:
        """Start long-term slot τ: bind CAVs, ask the base policy for its controls (as ``CoSimulation.step`` does,
        before any request), the shield's bounds, and the observation's long-term part."""
        self._bind(view)
        self._base_controls = self.base.long_term(view)
        c = self._base_controls
        zero = np.zeros(view.cav_rows.size)
        cfg = self.config
        self._bound_u = shield_bound(view, cfg)
        """(n,) the shield's acceleration bound of the view's CAVs for this slot (reused by :meth:`_controls`)."""
        self._shield = shielded_command(self._bound_u, c.u_mps2,
                                        c.emergency if c.emergency is not None else zero.astype(bool), zero, cfg)
        self._long_features(view)

    # ------------------------------------------------------------------------------------------ step
    def step(self, cav_action: np.ndarray, rsu_action: np.ndarray) -> StepResult:
        """Advance one short-term slot. Actions: (N, 2) and (R, 2·S), float, nominally in [−1, 1]."""
        lay = self.layout
        cav_action = _as_actions("cav", cav_action, (lay.n_cav, lay.cav_act_dim))
        rsu_action = _as_actions("rsu", rsu_action, (lay.n_rsu, lay.rsu_act_dim))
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
        phase_long = self.t == 0
        if phase_long:
            sim.commit_long(self._controls(view, cav_action))
        short = sim.prepare_short(self.t)
        base = self.base
        requests = base.requests(short)
        plan = base.radio_plan(short, np.asarray(requests, bool) & (short.candidates.rows >= 0))
        plan = self._beams(plan, short, rsu_action)
        sim.commit_short(requests, plan)
        rsu_reward = self._rsu_rewards().astype(np.float32)
        self._steps += 1
        self.t += 1
        closes = self.t == self.n_short
        if closes:
            self.t = 0
            sim.finish_long()
            snap = sim.snapshot
            acted = self._cav_slot >= 0
            ids = np.asarray(view.cav_ids, dtype=object)[acted]
            slots = self._cav_slot[acted]
            rows = snap.index_of(ids.tolist()) if ids.size else np.zeros(0, np.int64)
            here = rows >= 0
            collided_ids = {v for c in snap.events.collisions for v in c[:2]}
            hit = np.array([v in collided_ids for v in ids[here].tolist()], bool)
            r = cav_rewards(snap, rows[here], hit, self.config)
            cav_reward[slots[here]] = r.total
            terms[slots[here]] = r.matrix
            terminated[slots[here]] = hit
            left[slots[~here]] = True
            self._release(snap.events.arrived)
            self.view = sim.prepare_long() if self._steps < self._n_steps_total else None
            if self.view is None:
                self.finished = True
            else:
                self._remap_served(self.view)
                self._open_long(self.view)
        truncated = self.finished or self._steps >= self._n_steps_total
        if truncated:
            self.finished = True
        self._short_features()
        return StepResult(cav_reward, terms, rsu_reward, terminated, left, truncated, phase_long, clipped, closes)

    def _controls(self, view: LongTermView, action: np.ndarray) -> Controls:
        """(u, α) of every CAV for the long-term slot: the base's controls, with the bound slots' actions applied as
        the shielded residual (``agents.cav_action: residual``) or instead of them (``direct``). Records the executed
        actions (:attr:`cav_executed`) and the residual's activity."""
        cfg = self.config
        agents, dyn = cfg.agents, cfg.traffic.dynamics
        base = self._base_controls
        u = np.array(base.u_mps2, float, copy=True)
        alpha = np.array(base.alpha_rad, float, copy=True)
        emergency = (np.zeros(u.size, bool) if base.emergency is None
                     else np.array(base.emergency, bool, copy=True))
        bound = self._cav_slot >= 0
        slots = self._cav_slot[bound]
        a = action[slots]
        self.cav_executed[:] = 0.0
        self.cav_risky[:] = False
        self.cav_clipped[:] = False
        if agents.cav_action == "residual":
            cmd = shielded_command(self._bound_u[bound], u[bound], emergency[bound], a[:, 0], cfg)
            u[bound] = cmd.u_mps2
            ex0 = np.where(cmd.delta_mps2 >= 0, cmd.delta_mps2 / agents.residual_up_mps2,
                           cmd.delta_mps2 / agents.residual_down_mps2)
            self.cav_executed[slots, 0] = ex0
            self.cav_risky[slots] = cmd.emergency
            self.cav_clipped[slots] = cmd.clipped
            self.activity.add(cmd)
            if agents.steer_residual:
                lim = steer_residual_bound_rad(view.snapshot.speed_mps[view.cav_rows[bound]], cfg)
                new = np.clip(alpha[bound] + a[:, 1] * lim, -dyn.steer_max_rad, dyn.steer_max_rad)
                self.cav_executed[slots, 1] = np.where(lim > 0, (new - alpha[bound]) / np.maximum(lim, 1e-12), 0.0)
                alpha[bound] = new
        else:
            u[bound] = dyn.accel_min_mps2 + (a[:, 0] + 1.0) * 0.5 * (dyn.accel_max_mps2 - dyn.accel_min_mps2)
            alpha[bound] = a[:, 1] * dyn.steer_max_rad
            emergency = emergency & ~bound
            self.cav_executed[slots] = a
        if not bound.any():
            return base
        return Controls(u, alpha, base.subscribe, emergency)

    def heuristic_cav_action(self) -> np.ndarray:
        """The CAV actions (N, 2) that reproduce the base policy: zeros with ``agents.cav_action: residual``; with
        ``direct``, the base controller's (u, α) in action units. A reference for trainers and for
        ``scripts/bench_env.py``."""
        lay = self.layout
        out = np.zeros((lay.n_cav, lay.cav_act_dim), np.float32)
        view = self.view
        if view is None or self.finished or self.config.agents.cav_action == "residual":
            return out
        dyn = self.config.traffic.dynamics
        base = self._base_controls
        bound = self._cav_slot >= 0
        span = dyn.accel_max_mps2 - dyn.accel_min_mps2
        a0 = 2.0 * (np.asarray(base.u_mps2)[bound] - dyn.accel_min_mps2) / span - 1.0
        a1 = np.asarray(base.alpha_rad)[bound] / max(dyn.steer_max_rad, 1e-12)
        out[self._cav_slot[bound], 0] = np.clip(a0, -1.0, 1.0)
        out[self._cav_slot[bound], 1] = np.clip(a1, -1.0, 1.0)
        return out

    def _beams(self, plan: RadioPlan, short: ShortTermView, rsu_action: np.ndarray) -> RadioPlan:
        """The base plan with the RSU residuals (module docstring); unchanged where every residual is 0."""
        srv = self._served
        if not srv.rows.size:
            return plan
        a = rsu_action.reshape(self.layout.n_rsu, SERVED_SLOTS, 2)[srv.owner, srv.slot]
        if not a.any():
            return plan
        n_veh = short.snapshot.n_vehicles
        offset = (np.zeros((self.layout.n_rsu, n_veh)) if plan.steer_offset_u is None
                  else np.array(plan.steer_offset_u, float, copy=True))
        power = (np.ones((self.layout.n_rsu, n_veh)) if plan.power_scale is None
                 else np.array(plan.power_scale, float, copy=True))
        offset[srv.owner, srv.rows] += a[:, 0] / self.config.radio.n_antennas
        power[srv.owner, srv.rows] *= 1.0 + np.minimum(a[:, 1], 0.0)
        return replace(plan, steer_offset_u=offset, power_scale=power)

    # ------------------------------------------------------------------------------------------ rewards
    def _rsu_rewards(self) -> np.ndarray:
        rec = self.sim.last_short
        out = rsu_rewards(rec.outcome, rec.failed_cav_rows, self.sim.long_state.clusters, self.layout.n_rsu,
                          self.config)
        self._remember_service(rec.allocation, rec.veh_rows, rec.outcome)
        return out

    def _remap_served(self, view: LongTermView) -> None:
        """The served lists hold snapshot rows; carry them over to the new long-term slot's rows by vehicle index
        (vehicles that left are dropped, the later ones move up)."""
        srv = self._served
        vidx = self.sim.long_state.vehicle_index
        order = np.argsort(vidx, kind="stable")
        pos = np.minimum(np.searchsorted(vidx, srv.index, sorter=order), max(vidx.size - 1, 0))
        keep = (vidx[order[pos]] == srv.index) if vidx.size else np.zeros(srv.index.size, bool)
        self._served = srv.take(keep, order[pos[keep]], self.layout.n_rsu)

    def _remember_service(self, alloc, active: np.ndarray, outcome) -> None:  # noqa: ANN001
        """What each RSU served in this slot (most RUs first, ties by row): its next observation and action slots."""
        n_ru = alloc.rho.sum(axis=1)
        cl = alloc.clusters
        first = cl >= 0
        for j in range(1, cl.shape[1]):  # an RSU listed twice in a cluster serves the vehicle once
            first[:, j] &= (cl[:, :j] != cl[:, j:j + 1]).all(axis=1)
        a_idx, l_idx = np.nonzero(first & (n_ru > 0)[:, None])
        owner = cl[a_idx, l_idx]
        order = np.lexsort((a_idx, -n_ru[a_idx], owner))
        a_idx, owner = a_idx[order], owner[order]
        if active.size:
            sinr_sum = np.nansum(outcome.sinr, axis=1)
            sinr_db = 10 * np.log10(np.maximum(sinr_sum / np.maximum(n_ru, 1), 1e-12))
        else:
            sinr_db = np.zeros(0)
        rows = active[a_idx]
        vidx = self.sim.long_state.vehicle_index[rows]
        full = _Served(owner, np.zeros(owner.size, np.int64), rows, vidx, sinr_db[a_idx],
                       n_ru[a_idx].astype(float))
        self._served = full.take(np.ones(owner.size, bool), rows, self.layout.n_rsu)

    # ------------------------------------------------------------------------------------------ observations
    def _long_features(self, view: LongTermView) -> None:
        """The parts of the CAV observation that are fixed for the long-term slot."""
        cfg = self.config
        snap, rows = view.snapshot, view.cav_rows
        lead = view.leader
        known = np.isfinite(lead.gap_m)
        own_speed = snap.speed_mps[rows]
        e = np.where(known, spacing_error_m(lead.gap_m, own_speed, cfg.safety), 0.0)
        ev = np.where(np.isfinite(lead.speed_mps), own_speed - lead.speed_mps, 0.0)
        free = np.nan_to_num(snap.allowed_speed_mps[rows], nan=own_speed)
        sh = self._shield
        own = np.stack([own_speed / 40.0, snap.accel_mps2[rows] / 5.0, snap.lateral_offset_m[rows] / 2.0,
                        view.heading_rel_rad * 10.0, free / 40.0, np.clip(e / 20.0, -5, 5), np.clip(ev / 10.0, -5, 5),
                        np.clip(sh.u_ctrl_mps2, -10.0, 10.0) / 5.0, sh.emergency,
                        sh.bound_mps2 / cfg.agents.residual_up_mps2], axis=1)
        accel_known = np.isfinite(lead.accel_mps2)
        leader = np.stack([known, np.nan_to_num(lead.gap_m / 100.0), np.nan_to_num(np.sqrt(lead.gap_var_m2) / 10.0,
                                                                                 posinf=10.0),
                           np.nan_to_num(lead.speed_mps / 40.0), np.nan_to_num(np.sqrt(lead.speed_var_m2ps2) / 5.0,
                                                                             posinf=10.0),
                           accel_known, np.nan_to_num(lead.accel_mps2 / 5.0), np.minimum(lead.age_s, 1.0)], axis=1)
        leader = np.clip(leader, -10.0, 10.0)
        cand = view.candidates
        c_valid = cand.rows >= 0
        c_feat = np.stack([c_valid, np.where(c_valid, cand.distance_m / 100.0, 0.0), cand.ahead,
                           np.minimum(cand.age_s, 1.0), voi_feature(cand.voi_bits)], axis=2)
        compact = self._compact(view)
        per_slot = np.zeros((rows.size, 4))
        full = np.concatenate([own, per_slot, leader, compact,
                               c_feat.reshape(rows.size, self.layout.n_candidates * len(CANDIDATE_FEATURES))], axis=1)
        bound = self._cav_slot >= 0
        self.cav_obs[self._cav_slot[bound]] = full[bound]
        self.cav_pos_m[self._cav_slot[bound]] = snap.pos_m[rows[bound], :2]

    def _compact(self, view: LongTermView) -> np.ndarray:
        """MODEL 8 compact augmented state: selected candidates by VoI, from the CAV's own knowledge (n_cav, K·6)."""
        sim = self.sim
        cand = view.candidates
        snap, rows = view.snapshot, view.cav_rows
        n, c = cand.rows.shape
        k = self.layout.n_slots
        vidx = sim.long_state.vehicle_index
        cav_idx = np.repeat(vidx[rows], c)
        tgt_idx = vidx[np.maximum(cand.rows, 0)].ravel()
        found, x, _, age = sim.perception.knowledge.lookup(cav_idx, tgt_idx, snap.time_s)
        lane = view.observers.lane_heading_rad
        h = np.stack([np.cos(lane), np.sin(lane)], axis=1)
        rel = x[:, :2].reshape(n, c, 2) - snap.pos_m[rows, None, :2]
        along = np.einsum("ncj,nj->nc", rel, h)
        lateral = np.einsum("ncj,nj->nc", rel, np.stack([-h[:, 1], h[:, 0]], axis=1))
        speed = np.einsum("ncj,nj->nc", x[:, 2:4].reshape(n, c, 2), h)
        feat = np.stack([found.reshape(n, c), along / 100.0, lateral / 10.0, speed / 40.0,
                         np.minimum(age.reshape(n, c), 1.0), voi_feature(cand.voi_bits)], axis=2)
        feat = np.nan_to_num(feat, nan=0.0, posinf=1.0, neginf=-1.0)
        score = np.where(cand.selected, np.nan_to_num(cand.voi_bits, nan=-np.inf), -np.inf)
        state, mask, _ = compact_state(score, feat[..., 1:], cand.selected & (cand.rows >= 0), k)
        out = np.concatenate([mask[..., None].astype(float), state], axis=2)
        return out.reshape(n, k * len(COMPACT_FEATURES))

    def _short_features(self) -> None:
        """Update the per-slot entries of the observations (last rate, pending items, phase); the rest was written
        at the start of the long-term slot by :meth:`_long_features`."""
        phase = np.array([self.t == 0, self.t / self.n_short], np.float32)
        if self.view is not None and self.sim is not None:
            view = self.view
            slots = self._cav_slot
            bound = slots >= 0
            sim = self.sim
            n = len(view.cav_ids)
            state = sim.long_state
            rate = state.rate_bps[view.cav_rows]
            pending = state.broadcasts.count if state.broadcasts is not None else np.zeros(n)
            cols = self.cav_obs[:, _PER_SLOT]
            b = slots[bound]
            cols[b, 0] = np.log10(1.0 + rate[bound]) / 9.0
            cols[b, 1] = np.asarray(pending)[bound] / 4.0
            cols[b, 2:] = phase
            self._rsu_features(view, phase)
        else:
            self.rsu_obs[:] = 0.0
            self.rsu_obs[:, -2:] = phase

    def _rsu_features(self, view: LongTermView, phase: np.ndarray) -> None:
        sim = self.sim
        snap = view.snapshot
        n_rsu = self.layout.n_rsu
        out = np.zeros((n_rsu, SERVED_SLOTS, len(RSU_SLOT_FEATURES)), np.float32)
        srv = self._served
        if srv.rows.size:
            rows, owner = srv.rows, srv.owner
            elapsed = self.t * sim.short_slot_s
            target = sim.predicted_position(snap, sim.long_state.antenna_at(elapsed), rows, elapsed)
            d, u = distance_and_cosine(target - sim.rsu_pos_m[owner], sim.rsu_axis[owner])
            out[owner, srv.slot] = np.stack([np.ones(rows.size), u, d / 500.0, snap.is_cav[rows], srv.sinr_db / 40.0,
                                             srv.rus / self.config.radio.n_resource_units], axis=1)
        self.rsu_obs[:, :-2] = out.reshape(n_rsu, -1)
        self.rsu_obs[:, -2:] = phase


@dataclass(frozen=True)
class _Served:
    """The vehicles each RSU observes and steers (at most S each), packed and sorted by (owner, slot)."""

    owner: np.ndarray
    """(n,) RSU index."""
    slot: np.ndarray
    """(n,) position in the RSU's observation/action, 0 … S−1."""
    rows: np.ndarray
    """(n,) snapshot rows of the current long-term slot."""
    index: np.ndarray
    """(n,) stable vehicle indices (to carry the rows over to the next long-term slot)."""
    sinr_db: np.ndarray
    rus: np.ndarray

    @classmethod
    def empty(cls) -> "_Served":
        z = np.zeros(0, np.int64)
        return cls(z, z, z, z, np.zeros(0), np.zeros(0))

    def take(self, keep: np.ndarray, rows: np.ndarray, n_rsu: int) -> "_Served":
        """The entries ``keep`` (order kept) with new ``rows``; slots renumbered and capped at S per RSU."""
        owner = self.owner[keep]
        start = np.searchsorted(owner, np.arange(n_rsu))
        slot = np.arange(owner.size) - start[owner] if owner.size else owner
        cap = slot < SERVED_SLOTS
        return _Served(owner[cap], slot[cap], np.asarray(rows)[cap], self.index[keep][cap], self.sinr_db[keep][cap],
                       self.rus[keep][cap])


def _as_actions(group: str, action: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{group} actions: expected shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{group} actions: non-finite values")
    return a


__all__ = ["CAV_ACTION_DIM", "EnvCore", "Layout", "OnboardController", "ResidualActivity", "StepResult", "SERVED_SLOTS",
           "cav_feature_names", "rsu_feature_names", "estimate_cav_slots", "SOURCE_ISAC", "SOURCE_ONBOARD",
           "SOURCE_V2X"]
