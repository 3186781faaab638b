"""The two-time-scale co-simulation of one scenario (MODEL 1; paper Algorithm 1). It composes, it holds no physics.

Per long-term slot τ (one SUMO step Δ):
  snapshot → departures/arrivals → each CAV's leader view (perception) → serving clusters (radio) → candidate
  sets and VoI update (voi) → CAV controls from the policy → MODEL 7 integration (traffic/kinematics) → V2X
  broadcasts queued to the CAVs that subscribed.
Per short-term slot t = 0 … T−1 (δ = Δ/T):
  extrapolated positions p(τ) + ṗ(τ)·tδ → requests β → radio plan (RU demand, beams) → OFDMA schedule →
  ``evaluate_slot`` → network tracks of the sensed vehicles → deliveries (MODEL 5 delivery test) into each CAV's
  knowledge → safety metrics from the ground truth and from each CAV's own view.
Then the CAV motion is applied and SUMO steps.

Decisions come from a :class:`isac_cosim.sim.types.Policy`; the co-simulation knows no RL. Observers (the MCAP
recorder) receive one :class:`LongSlotRecord` and T :class:`ShortSlotRecord` per long-term slot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from isac_cosim import safety
from isac_cosim.radio import procedures as radio_modes
from isac_cosim.config import Config
from isac_cosim.sim.types import Candidates, Controls, LeaderView, LongTermView, Policy, RadioPlan, ShortTermView
from isac_cosim.errors import NumericalError
from isac_cosim.sim.perception import Estimates, Perception, v2x_estimates
from isac_cosim.radio.allocation import Allocation, make_scheduler, serving_clusters
from isac_cosim.radio.beams import Beams
from isac_cosim.radio.comms import delivers
from isac_cosim.radio.geometry import SlotGeometry
from isac_cosim.radio.slot import RadioOutcome, evaluate_slot
from isac_cosim.sim.registry import VehicleRegistry
from isac_cosim.traffic.backend import TrafficBackend
from isac_cosim.traffic.kinematics import CavDynamics
from isac_cosim.traffic.rsus import RsuSite
from isac_cosim.traffic.snapshot import TrafficSnapshot
from isac_cosim.sim.records import (IndexedValues, LongSlotRecord, Observer, RunStats, ShortSlotRecord, Timers,  # noqa: F401
                                run_summary)
from isac_cosim.sim.selection import Selection, SelectionInputs
MIN_LOS_COSINE = 0.05
"""Radial velocities whose line of sight is this close to perpendicular to the road give no speed estimate."""



@dataclass
class _LongSlot:
    """State shared by the phases of one long-term slot."""

    view: LongTermView
    antenna: np.ndarray
    vel: np.ndarray
    clusters: np.ndarray
    v_end: np.ndarray | None = None
    dq: np.ndarray | None = None
    pending: dict | None = None
    short: ShortTermView | None = None
    last: tuple | None = None


class CoSimulation:
    """MODEL 1 for one scenario; see the module docstring."""

    def __init__(self, backend: TrafficBackend, rsus: Sequence[RsuSite], config: Config, policy: Policy,
                 observers: Sequence[Observer] = ()) -> None:
        self.backend = backend
        self.config = config
        self.policy = policy
        self.observers = list(observers)
        self.rsu_ids = [s.rsu_id for s in rsus]
        self.rsu_pos_m = np.array([s.pos_m for s in rsus], float).reshape(-1, 3)
        self.rsu_axis = np.array([s.axis for s in rsus], float).reshape(-1, 3)
        self.long_slot_s = backend.step_length_s
        self.n_short = config.time.short_slots
        self.short_slot_s = self.long_slot_s / self.n_short
        seeds = np.random.SeedSequence(config.seed).spawn(4)
        self.rng_radio = np.random.default_rng(seeds[0])
        self.rng_probe = np.random.default_rng(seeds[3])
        """Noise of the first pass of the two-pass benchmark radio modes (``radio_modes.py``)."""
        self.perception = Perception(config.perception, np.random.default_rng(seeds[1]))
        self.policy.reset(int(seeds[2].generate_state(1)[0]))
        self.dynamics = CavDynamics(config.traffic.dynamics)
        self.scheduler = make_scheduler(config.radio.scheduler, config.radio.ru_pattern)
        self._liu_rr = radio_modes.LiuRoundRobin(len(rsus))
        self.registry = VehicleRegistry()
        self.truth = safety.SafetyAccumulator(self.short_slot_s)
        self.own_view = safety.SafetyAccumulator(self.short_slot_s)
        self.stats = RunStats()
        self.timers = Timers()
        self.selection = Selection(config, self.long_slot_s)
        self._roles: dict[str, bool] = {}
        self._rate = IndexedValues(0.0)
        self._crb_theta = IndexedValues(np.nan)
        self._crb_d = IndexedValues(np.nan)
        self._last_u = IndexedValues(0.0)
        self._vidx = np.zeros(0, np.int64)
        self._rate_rows = np.zeros(0)
        self.snapshot: TrafficSnapshot | None = None
        self.start_time_s = 0.0
        self.long_slots = 0
        self.stop_when_empty = True

    # ------------------------------------------------------------------------------------------ lifecycle
    def start(self) -> TrafficSnapshot:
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
        return self.long_slots * self.long_slot_s

    def summary(self) -> dict:
        """The run summary so far (``metrics.json`` without the wall time); see :func:`run_summary`."""
        return run_summary(self.truth, self.own_view, self.stats, list(self._roles.values()), self.sim_seconds,
                           len(self.rsu_ids))

    # ------------------------------------------------------------------------------------------ one slot τ
    def step(self) -> bool:
        """Run one long-term slot (T short-term slots) with ``self.policy`` and step SUMO.

        Returns False when the demand is exhausted. The same slot can be driven from outside, phase by phase,
        with :meth:`prepare_long`, :meth:`commit_long`, :meth:`prepare_short`, :meth:`commit_short` and
        :meth:`finish_long` (the RL environment does that).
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
        vehicle_index = self.registry.indices(snap.ids.tolist())
        self._vidx = vehicle_index
        self._rate_rows = self._rate.get(vehicle_index)
        cav_rows = np.flatnonzero(snap.is_cav)
        cav_ids = tuple(snap.ids[cav_rows].tolist())
        with self.timers("perception"):
            leader = self.perception.leader_view(snap, cav_rows, vehicle_index)
        with self.timers("radio"):
            antenna = snap.pos_m.copy()
            antenna[:, 2] += self.config.radio.vehicle_antenna_height_m
            clusters = (serving_clusters(self.rsu_pos_m, antenna, self.config.radio.cluster_size)
                        if len(self.rsu_ids) else np.zeros((snap.n_vehicles, 0), np.int64))
        with self.timers("voi"):
            candidates, bc_rows, bc_voi = self.selection.update(snap, cav_rows, cav_ids, leader, SelectionInputs(
                vehicle_index, self._rate_rows, self._last_u, self.dynamics.heading_of(list(cav_ids)),
                self.perception.knowledge_age_s, self.stats, self.long_slots))
        view = LongTermView(snap.time_s, snap, cav_rows, cav_ids, leader, self.dynamics.heading_of(list(cav_ids)),
                            candidates, bc_rows, bc_voi, self.config)
        self._slot = _LongSlot(view=view, antenna=antenna, vel=snap.velocity_mps, clusters=clusters)
        return view

    def commit_long(self, controls: Controls) -> None:
        """Apply the long-term decision: MODEL 7 integration and the V2X broadcasts of this slot."""
        slot = self._slot
        view = slot.view
        snap, cav_rows, cav_ids = view.snapshot, view.cav_rows, view.cav_ids
        self._check_controls(controls, cav_ids, snap.time_s)
        with self.timers("traffic"):
            _, slot.v_end, slot.dq = self.dynamics.advance(
                list(cav_ids), snap.speed_mps[cav_rows], snap.lateral_offset_m[cav_rows], snap.accel_mps2[cav_rows],
                controls.u_mps2, controls.alpha_rad, self.long_slot_s, self.n_short)
        self._last_u.set(self._vidx[cav_rows], np.asarray(controls.u_mps2, float))
        slot.pending = self._queue_broadcasts(snap, cav_rows, controls, view.cav_broadcast_rows)
        record = LongSlotRecord(snap.time_s, snap, self._vidx, cav_rows, controls, view.leader, view.candidates,
                                self.registry.take_new(), view.cav_broadcast_rows, view.cav_broadcast_voi_bits)
        if self.observers:
            with self.timers("observers"):
                for obs in self.observers:
                    obs.on_long_slot(record)

    def finish_long(self) -> None:
        """Hand the CAV motion to SUMO and step it (the end of long-term slot τ)."""
        slot = self._slot
        with self.timers("traffic"):
            self.backend.apply(slot.view.cav_ids, slot.v_end, slot.dq)
            self.snapshot = self.backend.step()
        self._check_snapshot(self.snapshot)
        self.long_slots += 1

    def _handle_events(self, snap: TrafficSnapshot) -> None:
        ev = snap.events
        new = [v for v in snap.ids.tolist() if v not in self._roles]
        if new:
            self._roles.update(zip(new, snap.is_cav[snap.index_of(new)].tolist()))
        if ev.arrived:
            gone = list(ev.arrived)
            self.perception.forget(self.registry.indices(gone))
            self.dynamics.forget(gone)
            self.selection.forget(gone)
        self.stats.collisions += len(ev.collisions)
        self.stats.teleports += len(ev.teleport_start)

    def _queue_broadcasts(self, snap: TrafficSnapshot, cav_rows: np.ndarray, controls: Controls,
                          bc_rows: np.ndarray) -> dict:
        """V2X items each CAV receives during this slot: the subscribed CAVs' states at τ (MODEL 5 items)."""
        if controls.subscribe is None or not np.any(controls.subscribe):
            return {"cav": np.zeros(0, np.int64), "rows": np.zeros(0, np.int64), "open": np.zeros(0, bool),
                    "count": np.zeros(cav_rows.size, np.int64), "est": None}
        sub = np.asarray(controls.subscribe, bool) & (bc_rows >= 0)
        pc, pk = np.nonzero(sub)
        b_rows = bc_rows[pc, pk]
        cav_pos = {r: i for i, r in enumerate(cav_rows.tolist())}
        u_b = np.asarray(controls.u_mps2, float)[[cav_pos[r] for r in b_rows.tolist()]]
        est = v2x_estimates(snap, b_rows, u_b)
        return {"cav": pc, "rows": b_rows, "open": np.ones(pc.size, bool),
                "count": np.bincount(pc, minlength=cav_rows.size), "est": est}

    # ------------------------------------------------------------------------------------------ slot t
    def prepare_short(self, t: int) -> ShortTermView:
        """The view of short-term slot t: extrapolated positions p(τ) + ṗ(τ)·tδ (MODEL 1) and radio state."""
        cfg = self.config
        slot = self._slot
        view = slot.view
        snap = view.snapshot
        elapsed = t * self.short_slot_s
        pos = slot.antenna + slot.vel * elapsed
        budget = int(cfg.radio.n_resource_units * max(len(self.rsu_ids), 1)
                     // (max(cfg.radio.cluster_size, 1) * cfg.radio.sense_rus))
        short = ShortTermView(snap.time_s + elapsed, t, self.short_slot_s, snap, pos, slot.vel, view.cav_rows,
                              view.cav_ids, view.leader, view.candidates, slot.pending["count"], self.rsu_pos_m,
                              self.rsu_axis, slot.clusters, self._rate_rows, budget, cfg,
                              predict_u=lambda rows: self._predicted_u(snap, pos, rows, elapsed),
                              age_fn=lambda: self._candidate_age(view, snap.time_s + elapsed))
        slot.short = short
        return short

    def commit_short(self, requests: np.ndarray, plan: RadioPlan) -> None:
        """Run short-term slot t with these requests β (n_cav, C) and this radio plan."""
        slot = self._slot
        short = slot.short
        snap, cav_rows, cav_ids = short.snapshot, short.cav_rows, short.cav_ids
        candidates = short.candidates
        req = np.asarray(requests, bool) & (candidates.rows >= 0)
        rc, rk = np.nonzero(req)
        n_req = np.bincount(rc, minlength=cav_rows.size)
        with self.timers("radio"):
            outcome, active, alloc = self._radio(snap, short, slot.clusters, plan)
        with self.timers("perception"):
            delivered, failed = self._deliver(snap, short.time_s, cav_rows, cav_ids, candidates, rc, rk, n_req,
                                              slot.pending, outcome, active)
        with self.timers("safety"):
            truth, truth_rows, own, own_rows = self._safety(snap, cav_rows, short.leader,
                                                            short.slot_index * self.short_slot_s)
        slot.last = (outcome, active, alloc, truth, truth_rows, delivered, failed)
        if self.observers:
            with self.timers("observers"):
                now = self.stats.counters()
                delta = {k: v - self._stats_mark[k] for k, v in now.items()}
                self._stats_mark = now
                rec = ShortSlotRecord(short.time_s, short.slot_index, active, alloc, outcome, cav_rows[rc],
                                      candidates.rows[rc, rk], cav_rows[delivered], cav_rows[failed], truth,
                                      truth_rows, own, own_rows, int(cav_rows.size), delta)
                for obs in self.observers:
                    obs.on_short_slot(rec)

    def _candidate_age(self, view: LongTermView, time_s: float) -> np.ndarray:
        cand = view.candidates.rows
        pc, pk = np.nonzero(cand >= 0)
        age = np.full(cand.shape, np.inf)
        if pc.size:
            age[pc, pk] = self.perception.knowledge_age_s(time_s, self._vidx[view.cav_rows[pc]],
                                                          self._vidx[cand[pc, pk]])
        return age

    def predicted_position(self, snap: TrafficSnapshot, pos: np.ndarray, rows: np.ndarray, elapsed: float
                           ) -> np.ndarray:
        """Positions (n, 3) the RSUs' trackers predict for snapshot ``rows``: CAVs from their broadcasts (exact at τ,
        extrapolated), HDVs from the network's track when it is fresh, else the extrapolated position (initial
        acquisition is not modelled)."""
        target = pos[rows].copy()
        hdv = np.flatnonzero(~snap.is_cav[rows])
        if hdv.size:
            found, est = self.perception.tracks.lookup(self._vidx[rows[hdv]])
            age = snap.time_s + elapsed - est.time_s
            fresh = found & (age <= self.config.perception.max_age_s)
            if fresh.any():
                heading = snap.heading_rad[rows[hdv[fresh]]]
                h = np.stack([np.cos(heading), np.sin(heading)], axis=1)
                target[hdv[fresh], :2] = est.xy_m[fresh] + (est.speed_mps[fresh] * age[fresh])[:, None] * h
        return target

    def _predicted_u(self, snap: TrafficSnapshot, pos: np.ndarray, rows: np.ndarray, elapsed: float) -> np.ndarray:
        """Direction cosines (R, n) toward :meth:`predicted_position` of snapshot ``rows``."""
        target = self.predicted_position(snap, pos, rows, elapsed)
        diff = target[None, :, :] - self.rsu_pos_m[:, None, :]
        d = np.sqrt(np.einsum("rvi,rvi->rv", diff, diff))
        return np.clip(np.einsum("rvi,ri->rv", diff, self.rsu_axis) / np.maximum(d, 1e-9), -1.0, 1.0)

    def _radio(self, snap: TrafficSnapshot, short: ShortTermView, clusters: np.ndarray, plan: RadioPlan
               ) -> tuple[RadioOutcome, np.ndarray, Allocation]:
        cfg = self.config.radio
        pos, vel = short.veh_pos_m, short.veh_vel_mps
        demand = np.asarray(plan.demand_ru, np.int64)
        active = np.flatnonzero(demand > 0)
        targets = None
        if plan.mode == "liu" and plan.overlay_targets is not None and len(plan.overlay_targets):
            active = np.union1d(active, np.asarray(plan.overlay_targets, np.int64))
            targets = np.searchsorted(active, np.asarray(plan.overlay_targets, np.int64))
        keys = self._vidx[active]
        cl = clusters[active][:, :1] if plan.beam == "single_rsu" else clusters[active]
        weight = np.asarray(plan.weight, float)[active]
        items = np.zeros(active.size) if plan.items is None else np.asarray(plan.items, float)[active]
        if plan.mode == "dou":
            geom = SlotGeometry(self.rsu_pos_m, self.rsu_axis, pos[active], vel[active], snap.is_cav[active])
            outcome, alloc = radio_modes.dou_slot(geom, self._beams(plan, short, active), demand[active],
                                                  self.scheduler.schedule, items, cl, weight, keys,
                                                  self.short_slot_s, cfg, self.rng_radio, self.rng_probe)
        else:
            alloc = self.scheduler.schedule(demand[active], cl, len(self.rsu_ids), cfg.n_resource_units,
                                            weight=weight, veh_keys=keys)
            keep = alloc.rho.any(axis=1)
            if targets is not None:
                keep[targets] = True
            if not keep.all():
                # only vehicles with RUs (or overlay targets) take part in the slot's radio
                kept = np.flatnonzero(keep)
                alloc = Allocation(alloc.clusters[kept], alloc.rho[kept])
                if targets is not None:
                    targets = np.searchsorted(kept, targets)
                active, items = active[kept], items[kept]
            geom = SlotGeometry(self.rsu_pos_m, self.rsu_axis, pos[active], vel[active], snap.is_cav[active])
            beams = self._beams(plan, short, active)
            if targets is not None:
                outcome = radio_modes.liu_slot(geom, beams, alloc, targets, items, self.short_slot_s, cfg,
                                               self.rng_radio, self.rng_probe, self._liu_rr)
            else:
                outcome = evaluate_slot(geom, beams, alloc, cfg, self.rng_radio)
        bad = ~np.isfinite(outcome.rate_bps)
        if bad.any():
            vid = snap.ids[active[np.flatnonzero(bad)[0]]]
            raise NumericalError(f"vehicle {vid!r} at t = {snap.time_s:.3f} s: non-finite rate from the radio layer")
        self._rate_rows = np.zeros(snap.n_vehicles)
        self._rate_rows[active] = outcome.rate_bps
        self._rate.set(self._vidx, self._rate_rows)
        self.stats.sum_rate_bps_total += float(outcome.rate_bps.sum())
        self.stats.short_slots += 1
        self.stats.sensed_pairs += int(outcome.detected.size)
        self.stats.detected_pairs += int(np.count_nonzero(outcome.detected))
        self._update_tracks(snap, short.time_s, pos, active, outcome, plan.doppler)
        return outcome, active, alloc

    def _beams(self, plan: RadioPlan, short: ShortTermView, active: np.ndarray) -> Beams:
        scale = None if plan.power_scale is None else np.clip(np.asarray(plan.power_scale)[:, active], 0.0, 1.0)
        if plan.beam == "angle_mrt":
            steer = short.predict_u(active)
            if plan.steer_offset_u is not None:
                steer = np.clip(steer + np.asarray(plan.steer_offset_u)[:, active], -1.0, 1.0)
            return Beams("angle_mrt", steer_u=steer, power_scale=scale)
        kind = "csi_mrt" if plan.beam == "single_rsu" else plan.beam
        return Beams(kind, power_scale=scale)

    def _update_tracks(self, snap: TrafficSnapshot, time_s: float, pos: np.ndarray, active: np.ndarray,
                       outcome: RadioOutcome, doppler: bool = True) -> None:
        """Fuse this slot's detections into the network's tracks (``perception.NetworkTracks``): the position from
        the radio's fusion; the speed measurement from the radial speeds projected on the lane direction,
        inverse-variance fused over RSUs (none without Doppler: the track filter then runs on positions)."""
        det = np.flatnonzero(outcome.detected)
        if det.size == 0:
            return
        pv = outcome.pair_veh[det]
        n_a = active.size
        valid = np.flatnonzero(outcome.est_valid)
        index = self._vidx[active[valid]]
        tracks = self.perception.tracks
        speed_val = np.zeros(valid.size)
        speed_var = np.full(valid.size, np.inf)
        if doppler:
            pr = outcome.pair_rsu[det]
            rows = active[pv]
            los = pos[rows] - self.rsu_pos_m[pr]
            los /= np.linalg.norm(los, axis=1, keepdims=True)
            heading = snap.heading_rad[rows]
            cosine = np.cos(heading) * los[:, 0] + np.sin(heading) * los[:, 1]
            usable = np.abs(cosine) >= MIN_LOS_COSINE
            w = np.where(usable, cosine**2 / outcome.var_vr_m2ps2[det], 0.0)
            s = np.where(usable, -outcome.vr_hat_mps[det] / np.where(usable, cosine, 1.0), 0.0)
            wsum = np.bincount(pv, weights=w, minlength=n_a)
            speed = np.bincount(pv, weights=w * s, minlength=n_a) / np.maximum(wsum, 1e-300)
            speed_var = np.where(wsum[valid] > 0, 1.0 / np.maximum(wsum[valid], 1e-300), np.inf)
            speed_val = np.where(wsum[valid] > 0, speed[valid], 0.0)
        inv_th = np.bincount(pv, weights=1.0 / outcome.crb_theta_rad2[det], minlength=n_a)
        inv_d = np.bincount(pv, weights=1.0 / outcome.crb_d_m2[det], minlength=n_a)
        tracks.update(index, time_s, outcome.est_xy_m[valid], outcome.est_cov_xy_m2[valid],
                      snap.heading_rad[active[valid]], speed_val, speed_var)
        self._crb_theta.set(index, 1.0 / inv_th[valid])
        self._crb_d.set(index, 1.0 / inv_d[valid])

    def _deliver(self, snap: TrafficSnapshot, time_s: float, cav_rows: np.ndarray, cav_ids: tuple[str, ...],
                 candidates: Candidates, rc: np.ndarray, rk: np.ndarray, n_req: np.ndarray, pending: dict,
                 outcome: RadioOutcome, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MODEL 5 delivery test per CAV: its bundle (open broadcasts + requested reports) arrives iff δ·R ≥ 8000·n."""
        open_count = (np.bincount(pending["cav"][pending["open"]], minlength=cav_rows.size)
                      if pending["cav"].size else np.zeros(cav_rows.size, np.int64))
        n_items = open_count + n_req
        want = np.flatnonzero(n_items > 0)
        if want.size == 0:
            return want, want
        rate_by_row = np.zeros(snap.n_vehicles)
        rate_by_row[active] = outcome.rate_bps
        ok = delivers(rate_by_row[cav_rows[want]], n_items[want], self.short_slot_s, self.config.radio.bsm_bytes)
        delivered, failed = want[ok], want[~ok]
        st = self.stats
        st.deliveries_attempted += want.size
        st.deliveries_failed += failed.size
        st.items_requested += int(n_items[want].sum())
        got = np.zeros(cav_rows.size, bool)
        got[delivered] = True
        if pending["cav"].size:
            sel = np.flatnonzero(pending["open"] & got[pending["cav"]])
            if sel.size:
                est = pending["est"]
                self.perception.receive(self._vidx[cav_rows[pending["cav"][sel]]],
                                        self._vidx[pending["rows"][sel]], _take(est, sel))
                pending["open"][sel] = False
                st.items_delivered += sel.size
        rsel = np.flatnonzero(got[rc])
        if rsel.size:
            tgt_rows = candidates.rows[rc[rsel], rk[rsel]]
            tgt_index = self._vidx[tgt_rows]
            found, est = self.perception.tracks.lookup(tgt_index)
            fresh = found & (time_s - est.time_s <= self.config.perception.max_age_s)
            st.items_delivered += int(rsel.size)
            st.items_empty += int(np.count_nonzero(~fresh))
            keep = np.flatnonzero(fresh)
            if keep.size:
                self.perception.receive(self._vidx[cav_rows[rc[rsel][keep]]], tgt_index[keep], _take(est, keep))
                st.crb_theta_sum_rad2 += float(self._crb_theta.get(tgt_index[keep]).sum())
                st.crb_d_sum_m2 += float(self._crb_d.get(tgt_index[keep]).sum())
                st.hdv_estimates_delivered += keep.size
        return delivered, failed

    def _safety(self, snap: TrafficSnapshot, cav_rows: np.ndarray, leader: LeaderView, elapsed: float
                ) -> tuple[safety.SlotSafety, np.ndarray]:
        cfg = self.config.safety
        lead = snap.leader_index[cav_rows]
        has = lead >= 0
        rows = cav_rows[has]
        v = snap.speed_mps[rows]
        v_l = snap.speed_mps[lead[has]]
        gap = safety.extrapolate_gap_m(snap.gap_m[rows], v, v_l, elapsed)
        truth = safety.evaluate(gap, v, v_l, cfg)
        self.truth.add(truth, cav_rows.size)
        own_speed = snap.speed_mps[cav_rows]
        known = np.isfinite(leader.gap_m) & np.isfinite(leader.speed_mps)
        gap_own = safety.extrapolate_gap_m(leader.gap_m[known], own_speed[known], leader.speed_mps[known], elapsed)
        own = safety.evaluate(gap_own, own_speed[known], leader.speed_mps[known], cfg)
        self.own_view.add(own, cav_rows.size)
        return truth, rows, own, cav_rows[known]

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


def _take(est: Estimates, sel: np.ndarray) -> Estimates:
    return Estimates(est.xy_m[sel], est.cov_xy_m2[sel], est.speed_mps[sel], est.speed_var_m2ps2[sel],
                     est.accel_mps2[sel], est.time_s[sel], est.source,
                     None if est.accel_var_m2ps4 is None else est.accel_var_m2ps4[sel])


