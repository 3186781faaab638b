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

Actions (float32 ``Box(−1, 1)``, rescaled inside; values outside are clipped and counted in
``info["clipped"]``):

* CAV, 2 + C: (a₀, a₁) set (u, α). With ``agents.cav_action: residual`` (default) they are residuals on the
  heuristic controller, u = u_ctrl + a₀·Δu_max (``agents.residual_accel_mps2``) and α = α_lane + a₁·α_max, both
  clipped to their MODEL 7 bounds, so a zero action drives like the heuristic policies; with ``direct``
  u ∈ [accel_min, accel_max] is an affine map of a₀ and α = a₁·α_max. Then one score per candidate slot;
  candidate c is requested iff its score > 0, and if the requests exceed the slot's RU-streams the highest
  scores win (``planning.budgeted``). CAVs subscribe to their leader's broadcast when the leader is a CAV.
* RSU, 2·S: for each of its S observed vehicles a steering offset a·(1/M) in direction cosine around the
  predicted direction (angle-MRT, ±half the main-lobe half-width) and a per-RU power share (a + 1)/2 of P_r/K.
  The S vehicles are those the RSU served in the previous short-term slot (most RUs first); a vehicle it serves
  now without having listed it gets the default beam (no offset, full power).

Observations (float32; all features scaled to O(1), VoI as bits/10 (:func:`voi_feature`); see
:func:`cav_feature_names`, :func:`rsu_feature_names`):

* CAV: own state and its spacing/velocity errors from its own view; its leader estimate with uncertainty and
  source; the compact augmented state (MODEL 8: the VoI-selected candidates, ordered by VoI, from what the CAV
  knows of them, masked when empty); the candidate set (validity, distance, ahead, age of information, VoI).
* RSU: for each of its S observed vehicles the predicted direction cosine, distance, role, last SINR and RUs.

Rewards (weights ``agents.reward``):

* CAV: w_ttc·min(Ξ, Ξ_cap)/Ξ_cap − w_risk·1[Ξ < Ξ_th] − w_spacing·|e|/d − w_velocity·|ẽ|/10
  − collision_penalty·1[collision]; from the ground truth of the slot. Without a leader: w_ttc.
* RSU: −w_crb·mean over its sensed pairs of [log₁₀(1 + CRB_θ/σ_θ,floor²) + log₁₀(1 + CRB_d/σ_d,floor²)]
  − w_rate·(deliveries to CAVs in its clusters that failed the rate constraint in the slot).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control.controller import heuristic_controls
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.sim.types import SOURCE_ISAC, SOURCE_ONBOARD, SOURCE_V2X, Controls, LongTermView
from isac_cosim.errors import UserError
from isac_cosim.radio.geometry import distance_and_cosine
from isac_cosim.safety import desired_gap_m, spacing_error_m
from isac_cosim.voi import compact_state
from isac_cosim.control.planning import budgeted, default_radio_plan, leader_subscription
from isac_cosim.traffic.setup import PreparedRun, expected_cav_departures, make_backend, prepare

SERVED_SLOTS = 8
"""S, vehicles per RSU observation/action."""
_PER_SLOT = slice(7, 11)
"""CAV observation columns that change every short-term slot: last rate, pending items, phase, slot fraction."""

OWN_FEATURES = ("speed", "accel", "lateral_offset", "heading_rel", "free_speed", "spacing_error",
                "velocity_error", "last_rate", "pending_items", "phase_long", "slot_fraction")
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
    return {"cav_obs_dim": len(cav_feature_names(k, c)), "cav_act_dim": 2 + c,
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
    cav_reward: np.ndarray
    rsu_reward: np.ndarray
    cav_terminated: np.ndarray
    truncated: bool
    phase_long: bool
    clipped: int


def estimate_cav_slots(run: PreparedRun) -> int:
    """An upper estimate of the CAVs that depart before the episode ends (warm-up included), from the demand."""
    return max(1, int(math.ceil(1.1 * expected_cav_departures(run))) + 4)


class EnvCore:
    """See the module docstring. Arrays only; no RL library types."""

    def __init__(self, scenario: str | Path, config: Config | None = None, *, route_files: Sequence[str] | None = None,
                 duration_s: float | None = None, n_cav_slots: int | None = None, isolate: bool | None = None,
                 observers: Sequence = ()):
        self.config = config or Config()
        self.observers = list(observers)
        self.run = prepare(scenario, self.config, route_files, policy="env", duration_s=duration_s)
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
        self.slot_vehicle: list[str | None] = [None] * n_cav
        self.clipped_total = 0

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
        backend = make_backend(run, isolate=self.isolate)
        self.sim = CoSimulation(backend, self.run.rsus, run.config, _EnvDriven(), self.observers,
                                road_map=self.run.scenario.road_map)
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
        self.rsu_obs[:] = 0.0
        self.t = 0
        self.unbound = 0
        self._served = _Served.empty()
        self._n_steps_total = int(round(self.run.duration_s / self.sim.long_slot_s)) * self.n_short
        self._steps = 0
        self.view = self.sim.prepare_long()
        self.finished = self.view is None
        if not self.finished:
            self._bind(self.view)
            self._long_features(self.view)
        self._short_features()

    def close(self) -> None:
        if self.sim is not None:
            self.sim.backend.close()
            self.sim = None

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

    # ------------------------------------------------------------------------------------------ step
    def step(self, cav_action: np.ndarray, rsu_action: np.ndarray) -> StepResult:
        """Advance one short-term slot. Actions: (N, 2 + C) and (R, 2·S), float, nominally in [−1, 1]."""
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
        rsu_reward = np.zeros(lay.n_rsu, np.float32)
        terminated = np.zeros(lay.n_cav, bool)
        if self.finished or sim is None:
            return StepResult(cav_reward, rsu_reward, terminated, True, False, clipped)
        view = self.view
        phase_long = self.t == 0
        if phase_long:
            sim.commit_long(self._controls(view, cav_action))
        short = sim.prepare_short(self.t)
        scores = np.full(view.candidates.rows.shape, -np.inf)
        bound = self._cav_slot >= 0
        if bound.any():
            s = cav_action[self._cav_slot[bound], 2:]
            scores[bound] = np.where(s > 0, s, -np.inf)
        requests = budgeted(scores, short)
        plan = default_radio_plan(short, requests)
        plan = self._beams(plan, short, rsu_action)
        sim.commit_short(requests, plan)
        cav_reward[:], rsu_reward[:] = self._rewards(short)
        self._steps += 1
        self.t += 1
        if self.t == self.n_short:
            self.t = 0
            sim.finish_long()
            snap = sim.snapshot
            gone = self._release(snap.events.arrived)
            terminated[gone] = True
            self._collisions = {v for c in snap.events.collisions for v in c[:2]}
            self.view = sim.prepare_long() if self._steps < self._n_steps_total else None
            if self.view is None:
                self.finished = True
            else:
                self._bind(self.view)
                self._remap_served(self.view)
                self._long_features(self.view)
        truncated = self.finished or self._steps >= self._n_steps_total
        if truncated:
            self.finished = True
        self._short_features()
        return StepResult(cav_reward, rsu_reward, terminated, truncated, phase_long, clipped)

    def _controls(self, view: LongTermView, action: np.ndarray | None) -> Controls:
        """(u, α) of every CAV: the action of bound slots (residual on, or instead of, the heuristic controller,
        ``agents.cav_action``), the heuristic controller elsewhere (everywhere if ``action`` is None). The controller's
        emergency braking (MODEL 7.4) overrides a residual; a direct action cannot brake beyond ``accel_min``."""
        cfg = self.config
        dyn = cfg.traffic.dynamics
        u, alpha, emergency = heuristic_controls(view, cfg)
        bound = self._cav_slot >= 0 if action is not None else np.zeros(view.cav_rows.size, bool)
        a = action[self._cav_slot[bound]] if action is not None else np.zeros((0, 2))
        if cfg.agents.cav_action == "residual":
            residual = np.clip(u[bound] + a[:, 0] * cfg.agents.residual_accel_mps2, dyn.accel_min_mps2,
                               dyn.accel_max_mps2)
            u[bound] = np.where(emergency[bound], u[bound], residual)
            alpha[bound] = np.clip(alpha[bound] + a[:, 1] * dyn.steer_max_rad, -dyn.steer_max_rad, dyn.steer_max_rad)
        else:
            u[bound] = dyn.accel_min_mps2 + (a[:, 0] + 1.0) * 0.5 * (dyn.accel_max_mps2 - dyn.accel_min_mps2)
            alpha[bound] = a[:, 1] * dyn.steer_max_rad
            emergency = emergency & ~bound
        return Controls(u, alpha, leader_subscription(view), emergency)

    def heuristic_cav_action(self) -> np.ndarray:
        """The CAV actions (N, 2 + C) that reproduce the heuristic controller: (u, α) of the CTH controller and lane
        keeping (MODEL 7) in action units (zeros with ``agents.cav_action: residual``, where the actor's (a₀, a₁)
        are added to that controller), request scores 0 (no requests; fill columns 2: to request). A reference
        for trainers (behaviour cloning, sanity checks) and for ``scripts/bench_env.py``."""
        lay = self.layout
        out = np.zeros((lay.n_cav, lay.cav_act_dim), np.float32)
        view = self.view
        if view is None or self.finished:
            return out
        if self.config.agents.cav_action == "residual":
            return out
        dyn = self.config.traffic.dynamics
        controls = self._controls(view, None)
        bound = self._cav_slot >= 0
        span = dyn.accel_max_mps2 - dyn.accel_min_mps2
        a0 = 2.0 * (controls.u_mps2[bound] - dyn.accel_min_mps2) / span - 1.0
        a1 = controls.alpha_rad[bound] / max(dyn.steer_max_rad, 1e-12)
        out[self._cav_slot[bound], 0] = np.clip(a0, -1.0, 1.0)
        out[self._cav_slot[bound], 1] = np.clip(a1, -1.0, 1.0)
        return out

    def _beams(self, plan, short, rsu_action: np.ndarray):  # noqa: ANN001, ANN202 - RadioPlan
        n_veh = short.snapshot.n_vehicles
        offset = np.zeros((self.layout.n_rsu, n_veh))
        power = np.ones((self.layout.n_rsu, n_veh))
        srv = self._served
        if srv.rows.size:
            a = rsu_action.reshape(self.layout.n_rsu, SERVED_SLOTS, 2)[srv.owner, srv.slot]
            offset[srv.owner, srv.rows] = a[:, 0] / self.config.radio.n_antennas
            power[srv.owner, srv.rows] = 0.5 * (a[:, 1] + 1.0)
        return replace(plan, steer_offset_u=offset, power_scale=power)

    # ------------------------------------------------------------------------------------------ rewards
    def _rewards(self, short) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
        cfg = self.config
        w = cfg.agents.reward
        lay = self.layout
        rec = self.sim.last_short
        outcome, active, alloc, truth, truth_rows = (rec.outcome, rec.veh_rows, rec.allocation, rec.truth,
                                                     rec.truth_cav_rows)
        snap = short.snapshot
        cav_r = np.zeros(lay.n_cav, np.float32)
        slots = self._cav_slot
        bound = slots >= 0
        cav_r[slots[bound]] = w.w_ttc
        if truth_rows.size:
            pos = np.searchsorted(short.cav_rows, truth_rows)
            s = slots[pos]
            ok = s >= 0
            ttc = np.minimum(truth.ttc_s, w.ttc_cap_s) / w.ttc_cap_s
            d_des = desired_gap_m(snap.speed_mps[truth_rows], cfg.safety)
            r = (w.w_ttc * ttc - w.w_risk * truth.risky - w.w_spacing * np.abs(truth.spacing_error_m) / d_des
                 - w.w_velocity * np.abs(truth.velocity_error_mps) / 10.0)
            cav_r[s[ok]] = r[ok]
        if short.slot_index == 0 and getattr(self, "_collisions", None):
            hit = [self.slot_of[v] for v in self._collisions if v in self.slot_of]
            cav_r[hit] -= w.collision_penalty
            self._collisions = set()
        rsu_r = np.zeros(lay.n_rsu, np.float32)
        if outcome.pair_rsu.size:
            rc = cfg.radio
            th_floor = math.radians(rc.floor_angle_deg) ** 2
            cost = (np.log10(1.0 + outcome.crb_theta_rad2 / max(th_floor, 1e-30))
                    + np.log10(1.0 + outcome.crb_d_m2 / max(rc.floor_range_m**2, 1e-30)))
            total = np.bincount(outcome.pair_rsu, weights=np.minimum(cost, 1e3), minlength=lay.n_rsu)
            count = np.bincount(outcome.pair_rsu, minlength=lay.n_rsu)
            rsu_r -= (w.w_crb * total / np.maximum(count, 1)).astype(np.float32)
        if rec.failed_cav_rows.size:
            cl = self.sim.long_state.clusters[rec.failed_cav_rows]
            viol = np.bincount(cl[cl >= 0].ravel(), minlength=lay.n_rsu)
            rsu_r -= (w.w_rate * viol).astype(np.float32)
        self._remember_service(alloc, active, outcome)
        return cav_r, rsu_r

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
        own = np.stack([own_speed / 40.0, snap.accel_mps2[rows] / 5.0, snap.lateral_offset_m[rows] / 2.0,
                        view.heading_rel_rad * 10.0, free / 40.0, np.clip(e / 20.0, -5, 5), np.clip(ev / 10.0, -5, 5)],
                       axis=1)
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


class _EnvDriven:
    """Placeholder policy: the environment drives the co-simulation phase by phase (CoSimulation.step unused)."""

    name = "env"

    def reset(self, seed: int) -> None:
        pass

    def long_term(self, view):  # noqa: ANN001, ANN201
        raise RuntimeError("the environment supplies the decisions")

    requests = radio_plan = long_term


def _as_actions(group: str, action: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{group} actions: expected shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{group} actions: non-finite values")
    return a


__all__ = ["EnvCore", "Layout", "StepResult", "SERVED_SLOTS", "cav_feature_names", "rsu_feature_names",
           "estimate_cav_slots", "SOURCE_ISAC", "SOURCE_ONBOARD", "SOURCE_V2X"]
