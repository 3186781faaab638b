"""The radio procedures of one short-term slot, as strategy objects chosen by name (MODEL 5, 12).

A policy's radio plan names its procedure (``RadioPlan.mode``); the co-simulation builds each procedure once per run
(:func:`make_procedure`, state such as round-robin pointers lives in the object) and hands it the slot's vehicles,
demand and beams as a :class:`SlotRequest`. Every procedure schedules the RUs, evaluates the slot on the radio layer
and returns a :class:`SlotResult`:

* :class:`Ofdma` (``ofdma``, MODEL 5): the RU scheduler's allocation; only vehicles that got RUs take part.
* :class:`LiuOverlay` (``liu``, ``liu_lite``, after Z. Liu et al. 2023, RIS-free): every (RSU, RU) cell adds an
  angle-MRT sensing beam toward a target, the targets taken in round robin per RSU. On a cell with a communication
  user c the sensing share is MODEL 12's closed form p_s* (``liu_share``) that keeps c's SINR at Γ_c, the SINR its
  items need on its RUs; idle cells sense with full power. A first evaluation of the slot with a separate noise
  stream measures what the closed form needs; the second is the slot that counts.
* :class:`DouNoma` (``dou``, ``dou_lite``, after Dou et al. 2023): CAVs inside one beam and one cluster are NOMA
  pairs (``noma_candidates``) sharing their RUs; the far user's share a_f ≥ ½ is the minimum that meets its rate
  (``noma_far_share``), and pairs that cannot meet it are dropped for the slot (two passes as above).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import Allocation, Scheduler
from isac_cosim.radio.array import dirichlet_gain
from isac_cosim.radio.beams import Beams
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry
from isac_cosim.radio.noma import (
    NomaPairs,
    noma_beams,
    noma_candidates,
    noma_far_share,
    pair_allocation,
    pair_demand,
    rate_sinr_target,
)
from isac_cosim.radio.overlay import SensingOverlay, liu_share
from isac_cosim.radio.slot import RadioOutcome, evaluate_slot, slot_sinr


@dataclass(frozen=True)
class SlotRequest:
    """One short-term slot as a procedure sees it; vehicle arrays over the V candidates of the slot.

    rsu_pos_m, rsu_axis: (R, 3) RSU geometry (MODEL 2)
    veh_pos_m, veh_vel_mps: (V, 3) antenna positions and velocities at this slot (MODEL 1)
    is_cav:    (V,) bool
    clusters:  (V, C) int64 serving clusters (−1 padded), already reduced to what the beam kind uses
    veh_keys:  (V,) int64 stable vehicle indices (the schedulers' fairness state is keyed by them)
    demand_ru: (V,) int64 RUs wanted; weight: (V,) scheduler priority; items: (V,) items each CAV expects
    overlay_targets: (L,) int64 indices into the V vehicles that sensing overlays illuminate (``liu``), or empty
    beams:     rows (n,) → the plan's :class:`Beams` toward those vehicles (``beams.planned_beams``)
    checked:   the geometry arrays already passed :class:`SlotGeometry`'s checks (float64 / bool, finite RSU and
               vehicle geometry, unit horizontal axes), so :meth:`geometry` does not check them again
    """

    rsu_pos_m: np.ndarray
    rsu_axis: np.ndarray
    veh_pos_m: np.ndarray
    veh_vel_mps: np.ndarray
    is_cav: np.ndarray
    clusters: np.ndarray
    veh_keys: np.ndarray
    demand_ru: np.ndarray
    weight: np.ndarray
    items: np.ndarray
    overlay_targets: np.ndarray
    beams: Callable[[np.ndarray], Beams]
    checked: bool = False

    def geometry(self, rows: np.ndarray) -> SlotGeometry:
        """The slot geometry of vehicles ``rows``."""
        make = SlotGeometry.checked if self.checked else SlotGeometry
        return make(self.rsu_pos_m, self.rsu_axis, self.veh_pos_m[rows], self.veh_vel_mps[rows], self.is_cav[rows])


@dataclass(frozen=True)
class SlotResult:
    """What a procedure did: ``rows`` (V_a,) indices into the request's vehicles that took part, their
    ``allocation`` and the radio layer's ``outcome`` (both over those V_a vehicles)."""

    rows: np.ndarray
    allocation: Allocation
    outcome: RadioOutcome


class RadioProcedure(Protocol):
    """A radio procedure (module docstring)."""

    name: str

    def run(self, request: SlotRequest, rng: np.random.Generator, probe_rng: np.random.Generator) -> SlotResult:
        """Schedule and evaluate one slot; ``probe_rng`` feeds first passes that only measure."""


class Ofdma:
    """MODEL 5: schedule the demand; vehicles without RUs leave the slot; one evaluation."""

    name = "ofdma"

    def __init__(self, scheduler: Scheduler, config: RadioConfig, n_rsus: int, slot_s: float) -> None:
        self.scheduler = scheduler
        self.config = config
        self.n_rsus = n_rsus
        self.slot_s = slot_s

    def _schedule(self, request: SlotRequest, demand: np.ndarray | None = None) -> Allocation:
        return self.scheduler.schedule(request.demand_ru if demand is None else demand, request.clusters,
                                       self.n_rsus, self.config.n_resource_units, weight=request.weight,
                                       veh_keys=request.veh_keys)

    @staticmethod
    def _keep(alloc: Allocation, keep: np.ndarray) -> tuple[np.ndarray, Allocation]:
        """Only vehicles with RUs (or that must stay, e.g. overlay targets) take part in the slot's radio."""
        if keep.all():
            return np.arange(keep.size), alloc
        kept = np.flatnonzero(keep)
        return kept, Allocation(alloc.clusters[kept], alloc.rho[kept])

    def run(self, request: SlotRequest, rng: np.random.Generator, probe_rng: np.random.Generator) -> SlotResult:
        """Schedule and evaluate one short-term slot (:class:`RadioProcedure`): RUs by the scheduler, then the
        radio layer on the vehicles that got some (MODEL 5). ``rng`` draws the slot's noise; ``probe_rng`` the first
        passes that only measure (the subclasses' two-pass procedures)."""
        alloc = self._schedule(request)
        rows, alloc = self._keep(alloc, np.asarray(alloc.rho.any(axis=1)))
        outcome = evaluate_slot(request.geometry(rows), request.beams(rows), alloc, self.config, rng)
        return SlotResult(rows, alloc, outcome)


class LiuOverlay(Ofdma):
    """``liu_lite``'s procedure: OFDMA plus one sensing overlay per (RSU, RU) cell, targets in round robin
    (module docstring). Holds the per-RSU round-robin pointers across slots."""

    name = "liu"

    def __init__(self, scheduler: Scheduler, config: RadioConfig, n_rsus: int, slot_s: float) -> None:
        super().__init__(scheduler, config, n_rsus, slot_s)
        self.offset = np.zeros(n_rsus, np.int64)

    def run(self, request: SlotRequest, rng: np.random.Generator, probe_rng: np.random.Generator) -> SlotResult:
        targets = np.asarray(request.overlay_targets, np.int64)
        if targets.size == 0:
            return super().run(request, rng, probe_rng)
        alloc = self._schedule(request)
        keep = np.asarray(alloc.rho.any(axis=1))
        keep[targets] = True
        rows, alloc = self._keep(alloc, keep)
        targets = np.searchsorted(rows, targets)
        geom = request.geometry(rows)
        outcome = self._slot(geom, request.beams(rows), alloc, targets, request.items[rows], rng, probe_rng)
        return SlotResult(rows, alloc, outcome)

    def _slot(self, geom: SlotGeometry, beams: Beams, alloc: Allocation, targets: np.ndarray, items: np.ndarray,
              rng: np.random.Generator, probe_rng: np.random.Generator) -> RadioOutcome:
        """``targets`` (L_t,) rows of ``geom`` to sense (no RUs of their own); ``items`` (V,)."""
        config = self.config
        n_rsu, n_ru, m = geom.n_rsus, config.n_resource_units, config.n_antennas
        first_sinr = slot_sinr(geom, beams, alloc, config, probe_rng)
        pg = pair_geometry(geom)
        served = np.full((n_rsu, n_ru), -1, np.int64)
        veh, ru = np.nonzero(alloc.rho)
        for c in range(alloc.clusters.shape[1]):
            r = alloc.clusters[veh, c]
            ok = r >= 0
            served[r[ok], ru[ok]] = veh[ok]
        steer = beams.steer_u if beams.steer_u is not None else pg.u
        rows_r, rows_k, rows_t = [], [], []
        for r in range(n_rsu):
            mine = targets[np.abs(pg.u[r, targets]) < 1.0]
            if mine.size == 0:
                continue
            pick = mine[(self.offset[r] + np.arange(n_ru)) % mine.size]
            self.offset[r] += n_ru
            rows_r.append(np.full(n_ru, r))
            rows_k.append(np.arange(n_ru))
            rows_t.append(pick)
        if not rows_r:
            return evaluate_slot(geom, beams, alloc, config, rng)
        r_, k_, t_ = np.concatenate(rows_r), np.concatenate(rows_k), np.concatenate(rows_t)
        c_ = served[r_, k_]
        busy = c_ >= 0
        n_rus = alloc.rho.sum(axis=1)
        gamma = sinr_targets(items, n_rus, self.slot_s, config)
        share = np.ones(r_.size)
        cb = c_[busy]
        g_cc = dirichlet_gain(pg.u[r_[busy], cb] - steer[r_[busy], cb], m)
        g_cs = dirichlet_gain(pg.u[r_[busy], cb] - steer[r_[busy], t_[busy]], m)
        share[busy] = liu_share(gamma[cb], np.nan_to_num(first_sinr[cb, k_[busy]]), g_cc, g_cs)
        overlay = SensingOverlay(r_, k_, t_, share, steer[r_, t_])
        return evaluate_slot(geom, beams, alloc, config, rng, overlay=overlay)


class DouNoma(Ofdma):
    """``dou_lite``'s procedure: NOMA pairs among the CAVs with demand, scheduled as one vehicle each (module
    docstring)."""

    name = "dou"

    def run(self, request: SlotRequest, rng: np.random.Generator, probe_rng: np.random.Generator) -> SlotResult:
        rows = np.arange(request.demand_ru.size)
        geom = request.geometry(rows)
        outcome, alloc = self._slot(geom, request, rng, probe_rng)
        return SlotResult(rows, alloc, outcome)

    def _slot(self, geom: SlotGeometry, request: SlotRequest, rng: np.random.Generator,
              probe_rng: np.random.Generator) -> tuple[RadioOutcome, Allocation]:
        config, clusters, demand = self.config, request.clusters, request.demand_ru
        beams = request.beams(np.arange(demand.size))
        pg = pair_geometry(geom)
        gain = np.zeros(geom.n_vehicles)
        valid = clusters >= 0
        for c in range(clusters.shape[1]):
            r = np.maximum(clusters[:, c], 0)
            gain += np.where(valid[:, c], 1.0 / pg.d_m[r, np.arange(geom.n_vehicles)] ** 2, 0.0)
        near, far = noma_candidates(pg.u, clusters, config.n_antennas, gain, eligible=geom.is_cav & (demand > 0))
        if near.size == 0:
            alloc = self._schedule(request)
            return evaluate_slot(geom, beams, alloc, config, rng), alloc
        trial = NomaPairs(near, far, np.ones(near.size))
        alloc = self._schedule(request, pair_demand(demand, trial))
        served = alloc.rho[far].any(axis=1)
        trial = NomaPairs(near[served], far[served], np.ones(int(served.sum())))
        paired_beams = noma_beams(beams, trial)
        if trial.near.size == 0:
            return evaluate_slot(geom, beams, alloc, config, rng), alloc
        first_sinr = slot_sinr(geom, paired_beams, pair_allocation(alloc, trial), config, probe_rng, noma=trial)
        rho_far = alloc.rho[trial.far]
        sinr_far = np.where(rho_far, np.nan_to_num(first_sinr[trial.far], nan=np.inf), np.inf).min(axis=1)
        gamma = sinr_targets(request.items[trial.far], rho_far.sum(axis=1), self.slot_s, config)
        share, feasible = noma_far_share(gamma, sinr_far)
        pairs = NomaPairs(trial.near[feasible], trial.far[feasible], share[feasible])
        final = pair_allocation(alloc, pairs) if pairs.near.size else alloc
        return evaluate_slot(geom, noma_beams(beams, pairs), final, config, rng, noma=pairs), final


def sinr_targets(items: np.ndarray, n_rus: np.ndarray, slot_s: float, config: RadioConfig) -> np.ndarray:
    """Γ (V,) each vehicle needs to carry ``items`` (V,) on its ``n_rus`` (V,) RUs in one slot (MODEL 5)."""
    rate = 8.0 * config.bsm_bytes * np.asarray(items, float) / slot_s
    return np.where(n_rus > 0, rate_sinr_target(rate, np.maximum(n_rus, 1), config.ru_bandwidth_hz), np.inf)


PROCEDURES: dict[str, type[Ofdma]] = {cls.name: cls for cls in (Ofdma, LiuOverlay, DouNoma)}
"""The procedures by the name a radio plan gives (``RadioPlan.mode``)."""


def make_procedure(name: str, scheduler: Scheduler, config: RadioConfig, n_rsus: int, slot_s: float) -> Ofdma:
    """A procedure by name for one run (``slot_s`` the short-term slot δ); ValueError for an unknown name."""
    try:
        cls = PROCEDURES[name]
    except KeyError:
        raise ValueError(f"radio procedure {name!r}: expected one of {', '.join(PROCEDURES)}") from None
    return cls(scheduler, config, n_rsus, slot_s)
