"""The two-time-scale co-simulation of one scenario (MODEL 1; paper Algorithm 1). It composes, it holds no physics.

Per long-term slot τ (one SUMO step Δ):
  snapshot → departures/arrivals → each CAV's leader view (``perception``) → serving clusters (``radio``) →
  candidate sets and VoI samples (``selection``, ``voi``) → CAV controls from the policy → MODEL 7 integration
  (``traffic/kinematics``) → V2X broadcasts queued to the CAVs that subscribed.
Per short-term slot t = 0 … T−1 (δ = Δ/T):
  extrapolated positions p(τ) + ṗ(τ)·tδ → requests β → radio plan → the plan's radio procedure
  (``radio/procedures``: schedule and evaluate) → network tracks of the sensed vehicles (``perception``) →
  deliveries (MODEL 5 delivery test) into each CAV's knowledge → safety metrics from the ground truth and from
  each CAV's own view (``safety``).
Then the CAV motion is applied and SUMO steps.

Decisions come from a :class:`isac_cosim.sim.types.Policy`; the co-simulation knows no RL. Drivers that act
between the phases (the RL environment) call :meth:`CoSimulation.prepare_long`, :meth:`~CoSimulation.commit_long`,
:meth:`~CoSimulation.prepare_short`, :meth:`~CoSimulation.commit_short` and :meth:`~CoSimulation.finish_long`, and
read the public state: :attr:`~CoSimulation.long_state` (:class:`~isac_cosim.sim.state.LongSlotState`),
:attr:`~CoSimulation.short_view` and :attr:`~CoSimulation.last_short` (the slot's
:class:`~isac_cosim.sim.records.ShortSlotRecord`). Observers (the MCAP recorder) receive one
:class:`LongSlotRecord` and T :class:`ShortSlotRecord` per long-term slot.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from isac_cosim import safety
from isac_cosim.config import Config
from isac_cosim.errors import NumericalError
from isac_cosim.growable import IndexedValues
from isac_cosim.radio.allocation import make_scheduler, serving_clusters
from isac_cosim.radio.beams import planned_beams, serving_subset
from isac_cosim.radio.comms import delivers
from isac_cosim.radio.geometry import SlotGeometry, distance_and_cosine
from isac_cosim.radio.procedures import Ofdma, SlotRequest, make_procedure
from isac_cosim.radio.sensing import fused_bound
from isac_cosim.sim.perception import Perception, leader_view, relative_to, v2x_states
from isac_cosim.sim.records import LongSlotRecord, Observer, RunStats, ShortSlotRecord, Timers, run_summary
from isac_cosim.sim.registry import VehicleRegistry
from isac_cosim.sim.selection import Selection, SelectionInputs
from isac_cosim.sim.state import Broadcasts, LongSlotState
from isac_cosim.sim.types import (
    Candidates,
    Controls,
    LeaderView,
    LongTermView,
    Observers,
    Policy,
    RadioPlan,
    ShortTermView,
    needs_spacing_voi,
)
from isac_cosim.traffic.backend import TrafficBackend
from isac_cosim.traffic.kinematics import CavDynamics
from isac_cosim.traffic.roadmap import RoadMap
from isac_cosim.traffic.rsus import RsuSite
from isac_cosim.traffic.snapshot import TrafficSnapshot

__all__ = ["CoSimulation", "LongSlotRecord", "Observer", "RunStats", "ShortSlotRecord", "run_summary"]

OVERRIDE_SPEED_MPS = 0.1
"""A realised speed this far from the commanded one counts as SUMO overriding the CAV (MODEL 7.2) [m/s]."""
OVERRIDE_LATERAL_M = 0.1
"""A realised lateral position this far from the commanded one counts as an override (MODEL 7.2) [m]."""
OVERRIDE_NEAR_M = 30.0
"""An override within this distance of a lane end counts as caused by it (MODEL 7.4a): by the junction (SUMO's right
of way) where the lane continues the CAV's route, by the lane end where it does not [m]."""
CAUSE_OTHER, CAUSE_JUNCTION, CAUSE_LANE_END = 0, 1, 2


@dataclass(frozen=True)
class _Commanded:
    """What the CAVs commanded in the last long-term slot, for the override check: ids (n,), end speed, lateral road
    position (lane centre + offset + commanded shift), edge (n,) and where an override would come from (n,) int
    (``CAUSE_*``)."""

    cav_ids: tuple[str, ...]
    speed_mps: np.ndarray
    lateral_m: np.ndarray
    edge: np.ndarray
    cause: np.ndarray


def _override_cause(snap: TrafficSnapshot, rows: np.ndarray) -> np.ndarray:
    """(n,) int ``CAUSE_*`` of the CAVs at ``rows``: on a junction lane or near a lane end that continues the route:
    junction; near the end of a lane that does not continue it: lane end; else other (MODEL 7.4a)."""
    lane = snap.lane_id[rows]
    internal = np.array([str(x).startswith(":") for x in lane.tolist()], bool)
    near = snap.lane_end_m[rows] < OVERRIDE_NEAR_M
    cont = snap.route_lanes_m[rows]
    wrong = np.zeros(rows.size, bool)
    if cont.shape[1]:
        j = np.clip(snap.lane_index[rows], 0, cont.shape[1] - 1)
        own = cont[np.arange(rows.size), j]
        valid = ~np.isnan(cont)
        best = np.max(np.where(valid, cont, -np.inf), axis=1)
        with np.errstate(invalid="ignore"):
            wrong = ~np.isnan(own) & (own < best - 1.0)
    return np.where(near & wrong, CAUSE_LANE_END, np.where(internal | near, CAUSE_JUNCTION, CAUSE_OTHER))


def _edges(lane_ids: np.ndarray) -> np.ndarray:
    """Edge of each SUMO lane id ('E_2' → 'E'; internal lanes ':J_0_1' → ':J_0')."""
    return np.array([lane.rpartition("_")[0] for lane in lane_ids.tolist()], dtype=object)


class CoSimulation:
    """MODEL 1 for one scenario; see the module docstring."""

    def __init__(self, backend: TrafficBackend, rsus: Sequence[RsuSite], config: Config, policy: Policy,
                 observers: Sequence[Observer] = (), road_map: RoadMap | None = None,
                 spacing_voi: bool | None = None) -> None:
        """``road_map`` (the scenario's lanes, ``traffic/roadmap.py``) makes every track road-constrained; without one
        (SUMO-free tests) tracks are isotropic. ``spacing_voi``: estimate the spacing VoI of the HDV candidates
        (MODEL 8); None = where the policy reads it (``sim.types.needs_spacing_voi``). A policy that is also an
        :class:`Observer` (a learned policy whose observation holds the last slot's outcome, ``env/policy.py``)
        receives every record too, after ``observers``."""
        self.backend = backend
        self.config = config
        self.policy = policy
        self.observers = list(observers)
        if isinstance(policy, Observer):
            self.observers.append(policy)
        self.rsu_ids = [s.rsu_id for s in rsus]
        self.rsu_pos_m = np.array([s.pos_m for s in rsus], float).reshape(-1, 3)
        self.rsu_axis = np.array([s.axis for s in rsus], float).reshape(-1, 3)
        self.long_slot_s = backend.step_length_s
        self.n_short = config.time.short_slots
        self.short_slot_s = self.long_slot_s / self.n_short
        seeds = np.random.SeedSequence(config.seed).spawn(4)
        self.rng_radio = np.random.default_rng(seeds[0])
        self.rng_probe = np.random.default_rng(seeds[3])
        """Noise of the first passes of the two-pass radio procedures (``radio/procedures.py``)."""
        self.perception = Perception(config.perception, np.random.default_rng(seeds[1]),
                                     config.radio.vehicle_antenna_height_m, road_map)
        self.policy.reset(int(seeds[2].generate_state(1)[0]))
        self.dynamics = CavDynamics(config.traffic.dynamics)
        self.scheduler = make_scheduler(config.radio.scheduler, config.radio.ru_pattern)
        self._procedures: dict[str, Ofdma] = {}
        self.registry = VehicleRegistry()
        self.truth = safety.SafetyAccumulator(self.short_slot_s)
        self.own_view = safety.SafetyAccumulator(self.short_slot_s)
        self.stats = RunStats()
        self.timers = Timers()
        self.selection = Selection(config, self.long_slot_s)
        self.spacing_voi = needs_spacing_voi(policy) if spacing_voi is None else spacing_voi
        self._roles: dict[str, str] = {}
        """SUMO id → "CAV", "HDV" or "other" of every vehicle seen."""
        self._is_cav: dict[str, bool] = {}
        self._rate = IndexedValues(0.0)
        self._crb_theta = IndexedValues(np.nan)
        self._crb_d = IndexedValues(np.nan)
        self._last_u = IndexedValues(0.0)
        self.snapshot: TrafficSnapshot | None = None
        self.long_state: LongSlotState | None = None
        """The current long-term slot's state (public; see :class:`~isac_cosim.sim.state.LongSlotState`)."""
        self.short_view: ShortTermView | None = None
        """The view of the current short-term slot (set by :meth:`prepare_short`)."""
        self.last_short: ShortSlotRecord | None = None
        """What the last :meth:`commit_short` did (the record observers also get)."""
        self.start_time_s = 0.0
        self.long_slots = 0
        self.stop_when_empty = True
        self._kinematics: tuple[np.ndarray, np.ndarray] | None = None
        self._collisions = safety.CollisionEvents()
        self._commanded: _Commanded | None = None
        self._leader_before: dict[str, str] = {}
        self._teleported: set[str] = set()

    @property
    def _long(self) -> LongSlotState:
        """The current long-term slot's state; a phase called out of order is a clear error."""
        if self.long_state is None:
            raise RuntimeError("no long-term slot is open: call prepare_long() first")
        return self.long_state

    @property
    def _short(self) -> ShortTermView:
        """The current short-term slot's view (set by :meth:`prepare_short`)."""
        if self.short_view is None:
            raise RuntimeError("no short-term slot is open: call prepare_short() first")
        return self.short_view

    # ------------------------------------------------------------------------------------------ lifecycle
    def start(self) -> TrafficSnapshot:
        """Start the traffic backend (SUMO warm-up included) and keep its first snapshot; returns it."""
        with self.timers("traffic"):
            self.snapshot = self.backend.start()
        self.start_time_s = self.snapshot.time_s
        self._check_snapshot(self.snapshot)
        return self.snapshot

    def run(self, duration_s: float | None, on_progress: Callable[[float], None] | None = None) -> dict:
        """Run until ``duration_s`` simulated seconds have passed (None: until the demand empties)."""
        if self.snapshot is None:
            self.start()
        n_slots = None if duration_s is None else int(round(duration_s / self.long_slot_s))
        self.stop_when_empty = n_slots is None
        while n_slots is None or self.long_slots < n_slots:
            if not self.step():
                break
            if on_progress is not None:
                on_progress(self.sim_seconds)
        return self.summary()

    @property
    def sim_seconds(self) -> float:
        """Simulated seconds run so far: long-term slots × Δ (the warm-up not counted)."""
        return self.long_slots * self.long_slot_s

    def summary(self) -> dict:
        """The run summary so far (``metrics.json`` without the wall time); see :func:`run_summary`."""
        out = run_summary(self.truth, self.own_view, self.stats, list(self._roles.values()), self.sim_seconds,
                          len(self.rsu_ids))
        notes = getattr(self.backend, "notes", None)
        if notes:
            out["run_notes"] = list(notes)
        return out

    # ------------------------------------------------------------------------------------------ one slot τ
    def step(self) -> bool:
        """Run one long-term slot (T short-term slots) with ``self.policy`` and step SUMO.

        Returns False when the demand is exhausted. The same slot can be driven from outside, phase by phase
        (module docstring).
        """
        view = self.prepare_long()
        if view is None:
            return False
        with self.timers("policy"):
            controls = self.policy.long_term(view)
        self.commit_long(controls)
        for t in range(self.n_short):
            short = self.prepare_short(t)
            with self.timers("policy"):
                req = self.policy.requests(short)
                plan = self.policy.radio_plan(short, np.asarray(req, bool) & (short.candidates.rows >= 0))
            self.commit_short(req, plan)
        self.finish_long()
        return True

    def prepare_long(self) -> LongTermView | None:
        """Start long-term slot τ: events, leader views, clusters, candidates and VoI. None when finished: the
        network is empty, no vehicle is expected any more and :attr:`stop_when_empty` is set (a run with a fixed
        duration clears it and records empty slots until its end)."""
        snap = self.snapshot
        assert snap is not None, "call start() first"
        if self.stop_when_empty and snap.n_vehicles == 0 and self.backend.finished():
            return None
        self._stats_mark = self.stats.counters()
        self._handle_events(snap)
        self._check_overrides(snap)
        self._count_cutins(snap)
        vehicle_index = self.registry.indices(snap.ids.tolist())
        rate_rows = self._rate.get(vehicle_index)
        cav_rows = np.flatnonzero(snap.is_cav)
        cav_ids = tuple(snap.ids[cav_rows].tolist())
        heading_rel = self.dynamics.heading_of(list(cav_ids))
        with self.timers("perception"):
            self.perception.observe(snap, cav_rows, vehicle_index)
            known = self.perception.known(snap, cav_rows, vehicle_index)
            observers = Observers.of(snap, cav_rows, heading_rel)
            relative = relative_to(known, observers)
            leader = leader_view(known, relative, observers, cav_rows.size)
        with self.timers("radio"):
            antenna = snap.pos_m.copy()
            antenna[:, 2] += self.config.radio.vehicle_antenna_height_m
            clusters = (serving_clusters(self.rsu_pos_m, antenna, self.config.radio.cluster_size)
                        if len(self.rsu_ids) else np.zeros((snap.n_vehicles, 0), np.int64))
        with self.timers("voi"):
            candidates, bc_rows, bc_voi = self.selection.update(snap, cav_rows, leader, SelectionInputs(
                vehicle_index, rate_rows, self._last_u, heading_rel, self.perception.knowledge_age_s,
                self.perception.tracks, observers, known, relative, self.rsu_pos_m, self.long_slots,
                self.spacing_voi))
        view = LongTermView(snap.time_s, snap, cav_rows, cav_ids, leader, heading_rel, candidates, bc_rows, bc_voi,
                            self.config, known, relative, observers, vehicle_index, rate_rows)
        self.long_state = LongSlotState(view, vehicle_index, antenna, snap.velocity_mps, clusters, rate_rows)
        return view

    def commit_long(self, controls: Controls) -> LongSlotRecord:
        """Apply the long-term decision: MODEL 7 integration and the V2X broadcasts of this slot."""
        state = self._long
        view = state.view
        snap, cav_rows, cav_ids = view.snapshot, view.cav_rows, view.cav_ids
        self._check_controls(controls, cav_ids, snap.time_s)
        with self.timers("traffic"):
            _, v_end, dq = self.dynamics.advance(
                list(cav_ids), snap.speed_mps[cav_rows], snap.lateral_offset_m[cav_rows], snap.accel_mps2[cav_rows],
                controls.u_mps2, controls.alpha_rad, self.long_slot_s, self.n_short, controls.emergency)
        self._kinematics = (v_end, dq)
        lateral_m = snap.lane_center_m[cav_rows] + snap.lateral_offset_m[cav_rows] + dq
        self._commanded = _Commanded(cav_ids, v_end, lateral_m, _edges(snap.lane_id[cav_rows]),
                                     _override_cause(snap, cav_rows))
        self._last_u.set(state.vehicle_index[cav_rows], np.asarray(controls.u_mps2, float))
        state.broadcasts = self._queue_broadcasts(snap, cav_rows, controls, view.cav_broadcast_rows)
        candidates = self._scored_candidates(view.candidates, controls)
        self.stats.add_voi(candidates.voi_bits[candidates.selected])
        record = LongSlotRecord(snap.time_s, snap, state.vehicle_index, cav_rows, controls, view.leader,
                                candidates, self.registry.take_new(), view.cav_broadcast_rows,
                                view.cav_broadcast_voi_bits)
        if self.observers:
            with self.timers("observers"):
                for obs in self.observers:
                    obs.on_long_slot(record)
        return record

    def _scored_candidates(self, candidates: Candidates, controls: Controls) -> Candidates:
        """The candidates with the VoI of the slot's decisions: the policy's own (``Controls.voi_bits``, selected
        where ≥ DL_th) where it hands one back, else the co-simulation's spacing VoI (MODEL 8)."""
        if controls.voi_bits is None:
            return candidates
        bits = np.asarray(controls.voi_bits, float)
        if bits.shape != candidates.rows.shape:
            raise ValueError(f"policy {self.policy.name}: voi_bits has shape {bits.shape}, expected "
                             f"{candidates.rows.shape}")
        selected = (candidates.rows >= 0) & (np.nan_to_num(bits, nan=-np.inf) >= self.config.voi.threshold_bits)
        return replace(candidates, voi_bits=bits, selected=selected)

    def finish_long(self) -> None:
        """Hand the CAV motion to SUMO and step it (the end of long-term slot τ)."""
        if self._kinematics is None:
            raise RuntimeError("finish_long() before commit_long(): no CAV motion to hand to SUMO")
        v_end, dq = self._kinematics
        with self.timers("traffic"):
            self.backend.apply(self._long.view.cav_ids, v_end, dq)
            self.snapshot = self.backend.step()
        self._check_snapshot(self.snapshot)
        self.long_slots += 1

    def _handle_events(self, snap: TrafficSnapshot) -> None:
        ev = snap.events
        new = [v for v in snap.ids.tolist() if v not in self._roles]
        if new:
            rows = snap.index_of(new)
            self._roles.update(zip(new, snap.role_labels()[rows].tolist()))
            self._is_cav.update(zip(new, snap.is_cav[rows].tolist()))
            labels = snap.role_labels()[rows]
            self.stats.cav_departed += int(np.count_nonzero(labels == "CAV"))
            self.stats.hdv_departed += int(np.count_nonzero(labels == "HDV"))
        self._teleported.update(ev.teleport_start)
        for vid in ev.arrived:
            role = self._roles.get(vid)
            if vid not in self._teleported and role in ("CAV", "HDV"):
                if role == "CAV":
                    self.stats.cav_arrived += 1
                else:
                    self.stats.hdv_arrived += 1
        if ev.arrived:
            gone = list(ev.arrived)
            index = self.registry.indices(gone)
            self.perception.forget(index)
            self.dynamics.forget(gone)
            self.selection.forget(index)
        self.stats.add_collisions(self._collisions.step(ev.collisions, self._is_cav))
        self.stats.teleports += len(ev.teleport_start)
        self.stats.vehicle_seconds += snap.n_vehicles * self.long_slot_s
        self.stats.cav_seconds += int(np.count_nonzero(snap.is_cav)) * self.long_slot_s
        self.stats.cav_speed_seconds_m += float(snap.speed_mps[snap.is_cav].sum()) * self.long_slot_s
        self.stats.hdv_seconds += int(np.count_nonzero(snap.role_labels() == "HDV")) * self.long_slot_s

    def _check_overrides(self, snap: TrafficSnapshot) -> None:
        """MODEL 7.2 ``sumo_override_ratio``: CAVs whose realised speed or lateral road position after the step
        differs from what the model gave for their command by more than :data:`OVERRIDE_SPEED_MPS` /
        :data:`OVERRIDE_LATERAL_M`. The lateral position is compared while the CAV stays on one edge (across
        junctions lanes are not comparable)."""
        cmd = self._commanded
        if cmd is None or not cmd.cav_ids:
            return
        rows = snap.index_of(list(cmd.cav_ids))
        here = rows >= 0
        if not here.any():
            return
        r = rows[here]
        speed_off = np.abs(snap.speed_mps[r] - cmd.speed_mps[here]) > OVERRIDE_SPEED_MPS
        same_edge = _edges(snap.lane_id[r]) == cmd.edge[here]
        lateral = snap.lane_center_m[r] + snap.lateral_offset_m[r]
        lateral_off = same_edge & (np.abs(lateral - cmd.lateral_m[here]) > OVERRIDE_LATERAL_M)
        self.stats.override_checked += int(r.size)
        off = speed_off | lateral_off
        self.stats.override_slots += int(np.count_nonzero(off))
        cause = cmd.cause[here][off]
        self.stats.override_junction += int(np.count_nonzero(cause == CAUSE_JUNCTION))
        self.stats.override_lane_end += int(np.count_nonzero(cause == CAUSE_LANE_END))
        self.stats.override_other += int(np.count_nonzero(cause == CAUSE_OTHER))

    def _count_cutins(self, snap: TrafficSnapshot) -> None:
        """MODEL 7.5 ``cutin_conflicts``: a CAV's predecessor is a new vehicle with Ξ < Ξ_th at that moment."""
        cav_rows = np.flatnonzero(snap.is_cav)
        ids = snap.ids[cav_rows]
        lead = snap.leader_index[cav_rows]
        before = np.array([self._leader_before.get(v, "") for v in ids.tolist()], dtype=object)
        known = np.array([v in self._leader_before for v in ids.tolist()], bool)
        has = lead >= 0
        ttc = np.full(cav_rows.size, np.inf)
        v = snap.speed_mps[cav_rows]
        ttc[has] = safety.time_to_collision_s(snap.gap_m[cav_rows[has]], v[has], snap.speed_mps[lead[has]])
        conflict = known & safety.cutin_conflicts(before, snap.leader_id[cav_rows], ttc,
                                                  safety.risk_threshold_s(v, self.config.safety))
        self.stats.cutin_conflicts += int(np.count_nonzero(conflict))
        self._leader_before = dict(zip(ids.tolist(), snap.leader_id[cav_rows].tolist()))

    def _queue_broadcasts(self, snap: TrafficSnapshot, cav_rows: np.ndarray, controls: Controls,
                          bc_rows: np.ndarray) -> Broadcasts:
        """V2X items each CAV receives during this slot: the subscribed CAVs' states at τ (MODEL 5 items)."""
        if controls.subscribe is None or not np.any(controls.subscribe):
            return Broadcasts.none(cav_rows.size)
        sub = np.asarray(controls.subscribe, bool) & (bc_rows >= 0)
        pc, pk = np.nonzero(sub)
        b_rows = bc_rows[pc, pk]
        u_b = np.asarray(controls.u_mps2, float)[np.searchsorted(cav_rows, b_rows)]
        return Broadcasts(pc, b_rows, np.ones(pc.size, bool), np.bincount(pc, minlength=cav_rows.size),
                          v2x_states(snap, b_rows, u_b))

    # ------------------------------------------------------------------------------------------ slot t
    def prepare_short(self, t: int) -> ShortTermView:
        """The view of short-term slot t: extrapolated positions p(τ) + ṗ(τ)·tδ (MODEL 1) and radio state."""
        cfg = self.config
        state = self._long
        view = state.view
        snap = view.snapshot
        elapsed = t * self.short_slot_s
        pos = state.antenna_at(elapsed)
        budget = int(cfg.radio.n_resource_units * max(len(self.rsu_ids), 1)
                     // (max(cfg.radio.cluster_size, 1) * cfg.radio.sense_rus))
        short = ShortTermView(snap.time_s + elapsed, t, self.short_slot_s, snap, pos, state.velocity_mps,
                              view.cav_rows, view.cav_ids, view.leader, view.candidates, state.broadcasts.count,
                              self.rsu_pos_m, self.rsu_axis, state.clusters, state.rate_bps, budget, cfg,
                              predict_u=lambda rows: self._predicted_u(snap, pos, rows, elapsed),
                              age_fn=lambda: self._candidate_age(view, snap.time_s + elapsed),
                              predict_pos=lambda rows: self.predicted_position(snap, pos, rows, elapsed))
        self.short_view = short
        return short

    def commit_short(self, requests: np.ndarray, plan: RadioPlan) -> ShortSlotRecord:
        """Run short-term slot t with these requests β (n_cav, C) and this radio plan."""
        state = self._long
        short = self._short
        snap, cav_rows = short.snapshot, short.cav_rows
        candidates = short.candidates
        req = np.asarray(requests, bool) & (candidates.rows >= 0)
        rc, rk = np.nonzero(req)
        n_req = np.bincount(rc, minlength=cav_rows.size)
        with self.timers("radio"):
            outcome, active, alloc = self._radio(snap, short, state, plan)
        with self.timers("perception"):
            delivered, failed = self._deliver(short.time_s, cav_rows, candidates, rc, rk, n_req, state, outcome,
                                              active)
        with self.timers("safety"):
            truth, truth_rows, own, own_rows = self._safety(snap, cav_rows, short.leader,
                                                            short.slot_index * self.short_slot_s)
        now = self.stats.counters()
        delta = {k: v - self._stats_mark[k] for k, v in now.items()}
        self._stats_mark = now
        record = ShortSlotRecord(short.time_s, short.slot_index, active, alloc, outcome, cav_rows[rc],
                                 candidates.rows[rc, rk], cav_rows[delivered], cav_rows[failed], truth, truth_rows,
                                 own, own_rows, int(cav_rows.size), delta)
        self.last_short = record
        if self.observers:
            with self.timers("observers"):
                for obs in self.observers:
                    obs.on_short_slot(record)
        return record

    def _candidate_age(self, view: LongTermView, time_s: float) -> np.ndarray:
        """(n_cav, C) age of each CAV's knowledge of each candidate (inf: none within the track timeout)."""
        state = self._long
        if state.candidate_last_s is None:
            cand = view.candidates.rows
            vidx = state.vehicle_index
            pc, pk = np.nonzero(cand >= 0)
            age = np.full(cand.shape, np.inf)
            if pc.size:
                age[pc, pk] = self.perception.knowledge_age_s(time_s, vidx[view.cav_rows[pc]], vidx[cand[pc, pk]])
            state.candidate_last_s = time_s - age
        age = time_s - state.candidate_last_s
        return np.where(age <= self.config.perception.track_timeout_s, age, np.inf)

    def predicted_position(self, snap: TrafficSnapshot, pos: np.ndarray, rows: np.ndarray, elapsed: float
                           ) -> np.ndarray:
        """Positions (n, 3) the RSUs' trackers predict for snapshot ``rows``: CAVs from their broadcasts (exact at τ,
        extrapolated), HDVs from the network's track when it is fresh (``NetworkTracks.predict_xy``), else the
        extrapolated position (initial acquisition is not modelled)."""
        target = pos[rows].copy()
        hdv = np.flatnonzero(~snap.is_cav[rows])
        if hdv.size:
            fresh, xy = self.perception.tracks.predict_position(self._long.vehicle_index[rows[hdv]],
                                                                snap.time_s + elapsed, self.config.perception.max_age_s)
            target[hdv[fresh], :2] = xy[fresh]
        return target

    def _predicted_u(self, snap: TrafficSnapshot, pos: np.ndarray, rows: np.ndarray, elapsed: float) -> np.ndarray:
        """Direction cosines (R, n) toward :meth:`predicted_position` of snapshot ``rows``."""
        target = self.predicted_position(snap, pos, rows, elapsed)
        _, u = distance_and_cosine(target[None, :, :] - self.rsu_pos_m[:, None, :], self.rsu_axis[:, None, :])
        return u

    def _procedure(self, name: str) -> Ofdma:
        proc = self._procedures.get(name)
        if proc is None:
            proc = self._procedures[name] = make_procedure(name, self.scheduler, self.config.radio,
                                                           len(self.rsu_ids), self.short_slot_s)
        return proc

    def _radio(self, snap: TrafficSnapshot, short: ShortTermView, state: LongSlotState, plan: RadioPlan):
        """The plan's radio procedure over the vehicles with demand (and overlay targets); returns (outcome,
        snapshot rows of the vehicles that took part, allocation)."""
        demand = np.asarray(plan.demand_ru, np.int64)
        candidates = np.flatnonzero(demand > 0)
        overlay = np.zeros(0, np.int64)
        if plan.overlay_targets is not None and len(plan.overlay_targets):
            candidates = np.union1d(candidates, np.asarray(plan.overlay_targets, np.int64))
            overlay = np.searchsorted(candidates, np.asarray(plan.overlay_targets, np.int64))
        n_veh = snap.n_vehicles
        if getattr(self, "_geometry_checked", None) is not state:
            # The geometry checks once per long-term slot: every short-term slot extrapolates these positions.
            SlotGeometry(self.rsu_pos_m, self.rsu_axis, state.antenna_pos_m, state.velocity_mps, snap.is_cav)
            self._geometry_checked = state
        checked = (short.veh_pos_m.dtype == np.float64 and short.veh_vel_mps.dtype == np.float64
                   and snap.is_cav.dtype == np.bool_)
        request = SlotRequest(
            self.rsu_pos_m, self.rsu_axis, short.veh_pos_m[candidates], short.veh_vel_mps[candidates],
            snap.is_cav[candidates], serving_subset(plan.beam, state.clusters[candidates]),
            state.vehicle_index[candidates], demand[candidates], np.asarray(plan.weight, float)[candidates],
            np.zeros(candidates.size) if plan.items is None else np.asarray(plan.items, float)[candidates], overlay,
            lambda rows: planned_beams(plan.beam, candidates[rows], short.predict_u, plan.steer_offset_u,
                                       plan.power_scale), checked)
        result = self._procedure(plan.mode).run(request, self.rng_radio, self.rng_probe)
        active, outcome = candidates[result.rows], result.outcome
        bad = ~np.isfinite(outcome.rate_bps)
        if bad.any():
            vid = snap.ids[active[np.flatnonzero(bad)[0]]]
            raise NumericalError(f"vehicle {vid!r} at t = {snap.time_s:.3f} s: non-finite rate from the radio layer")
        state.rate_bps = np.zeros(n_veh)
        state.rate_bps[active] = outcome.rate_bps
        self._rate.set(state.vehicle_index, state.rate_bps)
        self.stats.sum_rate_bps_total += float(outcome.rate_bps.sum())
        self.stats.short_slots += 1
        self.stats.sensed_pairs += int(outcome.detected.size)
        self.stats.detected_pairs += int(np.count_nonzero(outcome.detected))
        self._update_tracks(snap, short.time_s, short.veh_pos_m, state.vehicle_index, active, outcome, plan.doppler)
        return outcome, active, result.allocation

    def _update_tracks(self, snap: TrafficSnapshot, time_s: float, pos: np.ndarray, vehicle_index: np.ndarray,
                       active: np.ndarray, outcome, doppler: bool) -> None:
        """This slot's detections into the network's tracks, and the fused CRBs of each sensed vehicle (for the
        run's CRB statistics of delivered reports)."""
        index = vehicle_index[active]
        valid = self.perception.tracks.ingest(time_s, outcome, index, snap.length_m[active], snap.width_m[active],
                                              self.rsu_pos_m, doppler)
        if valid.size:
            det = np.flatnonzero(outcome.detected)
            pv = outcome.pair_veh[det]
            self._crb_theta.set(index[valid], fused_bound(pv, outcome.crb_theta_rad2[det], active.size)[valid])
            self._crb_d.set(index[valid], fused_bound(pv, outcome.crb_d_m2[det], active.size)[valid])

    def _deliver(self, time_s: float, cav_rows: np.ndarray, candidates: Candidates, rc: np.ndarray, rk: np.ndarray,
                 n_req: np.ndarray, state: LongSlotState, outcome, active: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """MODEL 5 delivery test per CAV: its bundle (open broadcasts + requested reports) arrives iff δ·R ≥ 8000·n.
        Returns the CAVs (positions in the view's CAV order) whose bundle was delivered and failed."""
        pending = state.broadcasts
        vidx = state.vehicle_index
        n_items = pending.open_count + n_req
        want = np.flatnonzero(n_items > 0)
        if want.size == 0:
            return want, want
        ok = delivers(state.rate_bps[cav_rows[want]], n_items[want], self.short_slot_s, self.config.radio.bsm_bytes)
        delivered, failed = want[ok], want[~ok]
        st = self.stats
        st.deliveries_attempted += want.size
        st.deliveries_failed += failed.size
        st.items_requested += int(n_items[want].sum())
        got = np.zeros(cav_rows.size, bool)
        got[delivered] = True
        if pending.cav.size:
            sel = np.flatnonzero(pending.open & got[pending.cav])
            if sel.size:
                snap = self._long.view.snapshot
                senders = pending.rows[sel]
                self.perception.receive_broadcasts(vidx[cav_rows[pending.cav[sel]]], vidx[senders],
                                                   pending.estimates[sel], snap.time_s, time_s,
                                                   snap.length_m[senders], snap.width_m[senders])
                pending.open[sel] = False
                st.items_delivered += sel.size
        rsel = np.flatnonzero(got[rc])
        if rsel.size:
            tgt_index = vidx[candidates.rows[rc[rsel], rk[rsel]]]
            fresh = self.perception.receive_reports(vidx[cav_rows[rc[rsel]]], tgt_index, time_s,
                                                    self.config.perception.max_age_s)
            st.items_delivered += int(rsel.size)
            st.items_empty += int(np.count_nonzero(~fresh))
            keep = np.flatnonzero(fresh)
            if state.candidate_last_s is not None:
                state.candidate_last_s[rc[rsel[keep]], rk[rsel[keep]]] = time_s
            if keep.size:
                st.crb_theta_sum_rad2 += float(self._crb_theta.get(tgt_index[keep]).sum())
                st.crb_d_sum_m2 += float(self._crb_d.get(tgt_index[keep]).sum())
                st.hdv_estimates_delivered += keep.size
        return delivered, failed

    def _safety(self, snap: TrafficSnapshot, cav_rows: np.ndarray, leader: LeaderView, elapsed: float
                ) -> tuple[safety.SlotSafety, np.ndarray, safety.SlotSafety, np.ndarray]:
        """MODEL 7.5 safety of the short-term slot ``elapsed`` after τ (truth, rear, the CAVs' own view), added to the
        accumulators. The snapshot and the leader views are the long-term slot's, so the first call evaluates all T
        slots at once ((T, n) arrays, the same element-wise arithmetic) and each call reads its row."""
        cached = getattr(self, "_safety_slots", None)
        if (cached is None or cached[0] is not snap or cached[1] is not leader or cached[2] is not cav_rows
                or elapsed not in cached[3]):
            grid = np.arange(self.n_short) * self.short_slot_s
            slot_of = {e: t for t, e in enumerate(grid.tolist())}
            if elapsed not in slot_of:
                grid, slot_of = np.array([elapsed]), {elapsed: 0}
            cached = self._safety_slots = (snap, leader, cav_rows, slot_of,
                                           self._safety_of_slots(snap, cav_rows, leader, grid[:, None]))
        t = cached[3][elapsed]
        truth_all, rows, rear, own_all, own_rows = cached[4]
        truth = safety.SlotSafety(truth_all.ttc_s[t], truth_all.threshold_s, truth_all.risky[t],
                                  truth_all.spacing_error_m[t], truth_all.velocity_error_mps)
        self.truth.add(truth, cav_rows.size)
        if rear is not None:
            self.stats.rear_instances += int(rear.risky.shape[1])
            self.stats.rear_risky += int(np.count_nonzero(rear.risky[t]))
        own = safety.SlotSafety(own_all.ttc_s[t], own_all.threshold_s, own_all.risky[t], own_all.spacing_error_m[t],
                                own_all.velocity_error_mps)
        self.own_view.add(own, cav_rows.size)
        return truth, rows, own, own_rows

    def _safety_of_slots(self, snap: TrafficSnapshot, cav_rows: np.ndarray, leader: LeaderView, elapsed: np.ndarray
                         ) -> tuple[safety.SlotSafety, np.ndarray, safety.SlotSafety | None, safety.SlotSafety,
                                    np.ndarray]:
        """(truth, its CAV rows, rear or None, own view, its CAV rows) at the times ``elapsed`` (T, 1) after τ: the
        gap-dependent arrays (T, n), the others (n,)."""
        cfg = self.config.safety
        lead = snap.leader_index[cav_rows]
        has = lead >= 0
        rows = cav_rows[has]
        v = snap.speed_mps[rows]
        v_l = snap.speed_mps[lead[has]]
        truth = safety.evaluate(safety.extrapolate_gap_m(snap.gap_m[rows], v, v_l, elapsed), v, v_l, cfg)
        follower = snap.follower_index[cav_rows]
        behind = follower >= 0
        rear = None
        if behind.any():
            v_f = snap.speed_mps[follower[behind]]
            v_c = snap.speed_mps[cav_rows[behind]]
            rear = safety.evaluate(safety.extrapolate_gap_m(snap.follower_gap_m[cav_rows[behind]], v_f, v_c, elapsed),
                                   v_f, v_c, cfg)
        own_speed = snap.speed_mps[cav_rows]
        known = np.isfinite(leader.gap_m) & np.isfinite(leader.speed_mps)
        gap_own = safety.extrapolate_gap_m(leader.gap_m[known], own_speed[known], leader.speed_mps[known], elapsed)
        own = safety.evaluate(gap_own, own_speed[known], leader.speed_mps[known], cfg)
        return truth, rows, rear, own, cav_rows[known]

    # ------------------------------------------------------------------------------------------ checks
    def _check_snapshot(self, snap: TrafficSnapshot) -> None:
        for name in ("pos_m", "speed_mps", "accel_mps2", "heading_rad"):
            arr = getattr(snap, name)
            bad = ~np.isfinite(arr).all(axis=tuple(range(1, arr.ndim)))
            if bad.any():
                vid = snap.ids[np.flatnonzero(bad)[0]]
                raise NumericalError(f"vehicle {vid!r} at t = {snap.time_s:.3f} s: non-finite {name} from traffic")

    def _check_controls(self, controls: Controls, cav_ids: tuple[str, ...], time_s: float) -> None:
        for name in ("u_mps2", "alpha_rad"):
            arr = np.asarray(getattr(controls, name), float)
            if arr.shape != (len(cav_ids),):
                raise ValueError(f"policy {self.policy.name}: {name} has shape {arr.shape}, expected ({len(cav_ids)},)")
            bad = ~np.isfinite(arr)
            if bad.any():
                vid = cav_ids[int(np.flatnonzero(bad)[0])]
                raise NumericalError(f"vehicle {vid!r} at t = {time_s:.3f} s: policy {self.policy.name} returned a "
                                     f"non-finite {name}")
