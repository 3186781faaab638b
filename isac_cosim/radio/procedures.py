"""The two-pass radio procedures of the MODEL 12 literature benchmarks, composed from the radio layer.

Both run on the same radio layer as every other policy (``radio/overlay.py``, ``radio/noma.py``); a first
evaluation of the slot with a separate noise stream measures what the closed-form rules need, and the second is
the slot that counts.

* :func:`liu_slot` (``liu_lite``, after Z. Liu et al. 2023, RIS-free): every (RSU, RU) cell adds an angle-MRT
  sensing beam toward a target, the targets taken in round robin per RSU. On a cell with a communication user c
  the sensing share is MODEL 12's closed form p_s* (``liu_share``) that keeps c's SINR at Γ_c, the SINR its items
  need on its RUs; idle cells sense with full power.
* :func:`dou_slot` (``dou_lite``, after Dou et al. 2023): CAVs inside one beam and one cluster are NOMA pairs
  (``noma_candidates``) sharing their RUs; the far user's share a_f ≥ ½ is the minimum that meets its rate
  (``noma_far_share``), and pairs that cannot meet it are dropped for the slot.
"""

from __future__ import annotations

import numpy as np

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import Allocation
from isac_cosim.radio.array import dirichlet_gain
from isac_cosim.radio.beams import Beams
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry
from isac_cosim.radio.noma import (NomaPairs, noma_beams, noma_candidates, noma_far_share, pair_allocation,
                                   pair_demand, rate_sinr_target)
from isac_cosim.radio.overlay import SensingOverlay, liu_share
from isac_cosim.radio.slot import RadioOutcome, evaluate_slot


def sinr_targets(items: np.ndarray, n_rus: np.ndarray, slot_s: float, config: RadioConfig) -> np.ndarray:
    """Γ (V,) each vehicle needs to carry ``items`` (V,) on its ``n_rus`` (V,) RUs in one slot (MODEL 5)."""
    rate = 8.0 * config.bsm_bytes * np.asarray(items, float) / slot_s
    return np.where(n_rus > 0, rate_sinr_target(rate, np.maximum(n_rus, 1), config.ru_bandwidth_hz), np.inf)


class LiuRoundRobin:
    """Per-RSU round-robin pointer over the sensing targets (state across slots)."""

    def __init__(self, n_rsus: int) -> None:
        self.offset = np.zeros(n_rsus, np.int64)


def liu_slot(geom: SlotGeometry, beams: Beams, alloc: Allocation, targets: np.ndarray, items: np.ndarray,
             slot_s: float, config: RadioConfig, rng: np.random.Generator, probe_rng: np.random.Generator,
             state: LiuRoundRobin) -> RadioOutcome:
    """liu_lite slot. ``targets`` (L_t,) rows of ``geom`` to sense (no RUs of their own); ``items`` (V,)."""
    if targets.size == 0:
        return evaluate_slot(geom, beams, alloc, config, rng)
    n_rsu, n_ru, m = geom.n_rsus, config.n_resource_units, config.n_antennas
    first = evaluate_slot(geom, beams, alloc, config, probe_rng)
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
        pick = mine[(state.offset[r] + np.arange(n_ru)) % mine.size]
        state.offset[r] += n_ru
        rows_r.append(np.full(n_ru, r))
        rows_k.append(np.arange(n_ru))
        rows_t.append(pick)
    if not rows_r:
        return evaluate_slot(geom, beams, alloc, config, rng)
    r_, k_, t_ = np.concatenate(rows_r), np.concatenate(rows_k), np.concatenate(rows_t)
    c_ = served[r_, k_]
    busy = c_ >= 0
    n_rus = alloc.rho.sum(axis=1)
    gamma = sinr_targets(items, n_rus, slot_s, config)
    share = np.ones(r_.size)
    cb = c_[busy]
    g_cc = dirichlet_gain(pg.u[r_[busy], cb] - steer[r_[busy], cb], m)
    g_cs = dirichlet_gain(pg.u[r_[busy], cb] - steer[r_[busy], t_[busy]], m)
    share[busy] = liu_share(gamma[cb], np.nan_to_num(first.sinr[cb, k_[busy]]), g_cc, g_cs)
    overlay = SensingOverlay(r_, k_, t_, share, steer[r_, t_])
    return evaluate_slot(geom, beams, alloc, config, rng, overlay=overlay)


def dou_slot(geom: SlotGeometry, beams: Beams, demand: np.ndarray, schedule, items: np.ndarray,  # noqa: ANN001
             clusters: np.ndarray, weight: np.ndarray, keys: np.ndarray, slot_s: float, config: RadioConfig,
             rng: np.random.Generator, probe_rng: np.random.Generator) -> tuple[RadioOutcome, Allocation]:
    """dou_lite slot: NOMA pairs among the CAVs with demand, scheduled as one vehicle each. ``schedule`` is
    ``scheduler.schedule``; returns the outcome and the final allocation."""
    pg = pair_geometry(geom)
    gain = np.zeros(geom.n_vehicles)
    valid = clusters >= 0
    for c in range(clusters.shape[1]):
        r = np.maximum(clusters[:, c], 0)
        gain += np.where(valid[:, c], 1.0 / pg.d_m[r, np.arange(geom.n_vehicles)] ** 2, 0.0)
    near, far = noma_candidates(pg.u, clusters, config.n_antennas, gain, eligible=geom.is_cav & (demand > 0))
    if near.size == 0:
        alloc = schedule(demand, clusters, geom.n_rsus, config.n_resource_units, weight=weight, veh_keys=keys)
        return evaluate_slot(geom, beams, alloc, config, rng), alloc
    trial = NomaPairs(near, far, np.ones(near.size))
    alloc = schedule(pair_demand(demand, trial), clusters, geom.n_rsus, config.n_resource_units, weight=weight,
                     veh_keys=keys)
    served = alloc.rho[far].any(axis=1)
    trial = NomaPairs(near[served], far[served], np.ones(int(served.sum())))
    paired_beams = noma_beams(beams, trial)
    if trial.near.size == 0:
        return evaluate_slot(geom, beams, alloc, config, rng), alloc
    first = evaluate_slot(geom, paired_beams, pair_allocation(alloc, trial), config, probe_rng, noma=trial)
    rho_far = alloc.rho[trial.far]
    sinr_far = np.where(rho_far, np.nan_to_num(first.sinr[trial.far], nan=np.inf), np.inf).min(axis=1)
    gamma = sinr_targets(items[trial.far], rho_far.sum(axis=1), slot_s, config)
    share, feasible = noma_far_share(gamma, sinr_far)
    pairs = NomaPairs(trial.near[feasible], trial.far[feasible], share[feasible])
    final = pair_allocation(alloc, pairs) if pairs.near.size else alloc
    return evaluate_slot(geom, noma_beams(beams, pairs), final, config, rng, noma=pairs), final
