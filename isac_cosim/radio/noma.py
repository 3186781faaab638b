"""NOMA pairs of the ``dou_lite`` benchmark: two vehicles in one beam, SIC at the near user (MODEL 12 step 1).

A pair (near n, far f) with the far user's power share a_f ∈ [½, 1] is served on every one of its RUs by one
beam per RSU of its (common) cluster: RSU r transmits f_rk (√a_f s_f + √(1 − a_f) s_n) with the pair beam f_rk
of total power p, so the pair occupies one stream slot of the OFDMA grid (the one place where two vehicles may
share an RSU and RU, MODEL 12). With S_v = the pair beam's received power at v (Σ_r |h_rvᴴ f_rk|² over the
cluster, non-coherent, or |Σ_r h_rvᴴ f_rk|² coherent, MODEL 5) and I_v the interference of every other beam:

    SINR_f = a_f S_f / ((1 − a_f) S_f + I_f + σ²)      (the near user's signal is noise to the far user)
    SINR_n = (1 − a_f) S_n / (I_n + σ²)                 (the near user decodes s_f first and cancels it: SIC)

Perfect SIC is assumed; it holds when the near user decodes s_f at least as well as the far user, which the
"near = larger large-scale gain" labelling of :func:`noma_candidates` makes the usual case. Victims of other
RSUs' streams see the pair beam's total power p, as for any stream.

Pair beam direction: :func:`noma_beams` steers each RSU's angle-MRT beam at the mean of the pair's two
predicted direction cosines (inside one beam, |u_n − u_f| < 1/M, so each user is within 1/(2M) of the
boresight: ≤ 0.9 dB of array gain lost, instead of up to 3.9 dB for the near user when steering at the far
one). :func:`isac_cosim.radio.slot.evaluate_slot` uses the far user's columns of ``Beams.steer_u`` and
``power_scale`` for the pair beam and requires the near user's columns to be equal to them.

Turning per-vehicle RU demand into a paired allocation: ``pair_demand`` (the far user asks for the pair,
the near user for nothing) before the scheduler, then ``pair_allocation`` (the near user gets the far user's
RUs and cluster) after it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from isac_cosim.radio.allocation import Allocation, NomaPairs, OfdmaError, StreamTable
from isac_cosim.radio.beams import Beams


def sic_sinrs(far_share: np.ndarray, far_signal_w: np.ndarray, far_interference_plus_noise_w: np.ndarray,
              near_signal_w: np.ndarray, near_interference_plus_noise_w: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """(SINR_f, SINR_n) of a NOMA pair (MODEL 12): a_f S_f / ((1 − a_f) S_f + I_f + σ²) and
    (1 − a_f) S_n / (I_n + σ²), S = the pair beam's received power; arrays broadcast, float64."""
    a = np.asarray(far_share, dtype=np.float64)
    s_f = np.asarray(far_signal_w, dtype=np.float64)
    sinr_far = a * s_f / ((1.0 - a) * s_f + far_interference_plus_noise_w)
    sinr_near = (1.0 - a) * np.asarray(near_signal_w, dtype=np.float64) / near_interference_plus_noise_w
    return sinr_far, sinr_near


def rate_sinr_target(rate_bps: np.ndarray, n_rus: np.ndarray, ru_bandwidth_hz: float) -> np.ndarray:
    """Γ = 2^{R/(n·w)} − 1: the SINR on each of n RUs that delivers R bit/s (MODEL 5); inf where n = 0 < R."""
    rate = np.asarray(rate_bps, dtype=np.float64)
    n = np.asarray(n_rus, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        spectral = np.where(rate > 0, rate / (n * ru_bandwidth_hz), 0.0)
    return np.expm1(np.log(2.0) * spectral)


def noma_far_share(gamma_min: np.ndarray, sinr_alone: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The smallest a_f ≥ ½ with SINR_f ≥ Γ_f (MODEL 12 dou_lite step 1), and whether Γ_f can be met at all.

    sinr_alone = S_f/(I_f + σ²), the far user's SINR with the whole pair beam (a_f = 1). The pair beam's total
    power does not depend on a_f, so neither does I_f; evaluating the slot once with far_share = 1 gives it
    exactly, per RU (use the smallest over the pair's RUs). SINR_f(a) = a·Γ₀/((1 − a)·Γ₀ + 1) ≥ Γ solves to

        a* = Γ (1 + Γ₀) / (Γ₀ (1 + Γ)),   a_f = max(½, a*),

    feasible iff a* ≤ 1, i.e. Γ ≤ Γ₀; where it is not, a_f = 1 (the pair should not be formed).
    gamma_min, sinr_alone broadcast; returns (far_share float64, feasible bool).
    """
    gamma = np.asarray(gamma_min, dtype=np.float64)
    alone = np.asarray(sinr_alone, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        a_star = np.where(gamma > 0, gamma * (1.0 + 1.0 / alone) / (1.0 + gamma), 0.0)
    feasible = gamma <= alone
    return np.where(feasible, np.clip(a_star, 0.5, 1.0), 1.0), feasible


def noma_candidates(u: np.ndarray, clusters: np.ndarray, n_antennas: int, gain: np.ndarray,
                    eligible: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Disjoint (near, far) pairs of vehicles inside one beam and one cluster (MODEL 12 dou_lite step 1).

    u:        (V,) direction cosines at one RSU common to each cluster (e.g. the lowest-index RSU of the
              vehicle's cluster), or (R, V) at every RSU, and then the in-beam test must hold at every RSU of the
              cluster
    clusters: (V, C) int64 serving clusters (−1 padded); vehicles pair only with the same RSU set
    gain:     (V,) large-scale gain (e.g. Σ_{r∈𝓡_v} (λ/4πd_rv)²); the larger of a pair is the near user
    eligible: (V,) bool or None, the vehicles that may be paired (e.g. CAVs with demand)

    Candidates are the vehicles with a cluster, sorted by (cluster, u); neighbours in that order within one beam,
    |u₁ − u₂| < 1/M, are linked, and each run of links is paired (0, 1), (2, 3), … — a maximum matching when the
    test is on one RSU (unit-interval graph), greedy otherwise. Array-based, O(V log V).
    Returns (near, far), each (Q,) int64, ordered by (cluster, u).
    """
    clusters = np.asarray(clusters, dtype=np.int64)
    u = np.asarray(u, dtype=np.float64)
    gain = np.asarray(gain, dtype=np.float64)
    ok = (clusters >= 0).any(axis=1)
    if eligible is not None:
        ok &= np.asarray(eligible, dtype=bool)
    cand = np.flatnonzero(ok)
    empty = np.zeros(0, dtype=np.int64)
    if cand.size < 2:
        return empty, empty
    _, group = np.unique(np.sort(clusters[cand], axis=1), axis=0, return_inverse=True)
    group = group.ravel()
    rsu_lo = np.where(clusters >= 0, clusters, np.iinfo(np.int64).max).min(axis=1)
    u_key = u[cand] if u.ndim == 1 else u[rsu_lo[cand], cand]
    order = np.lexsort((cand, u_key, group))
    a, b = cand[order[:-1]], cand[order[1:]]
    width = 1.0 / n_antennas
    link = (group[order[:-1]] == group[order[1:]]) & (np.abs(u_key[order[1:]] - u_key[order[:-1]]) < width)
    if u.ndim == 2:
        rs = clusters[a]
        valid = rs >= 0
        rs = np.maximum(rs, 0)
        du = np.abs(u[rs, a[:, None]] - u[rs, b[:, None]])
        link &= ((du < width) | ~valid).all(axis=1)
    idx = np.arange(link.size)
    start = link & ~np.concatenate([[False], link[:-1]])
    run_start = np.maximum.accumulate(np.where(start, idx, 0))
    pick = link & ((idx - run_start) % 2 == 0)
    x, y = a[pick], b[pick]
    x_near = gain[x] >= gain[y]
    return np.where(x_near, x, y), np.where(x_near, y, x)


def noma_beams(beams: Beams, pairs: NomaPairs) -> Beams:
    """``beams`` with one beam per pair: angle-MRT steer_u of both vehicles set to the mean of their two
    predicted direction cosines (per RSU), and power_scale of the near user set to the far user's (MODEL 12)."""
    steer, scale = beams.steer_u, beams.power_scale
    if steer is not None:
        steer = steer.copy()
        mean = 0.5 * (steer[:, pairs.near] + steer[:, pairs.far])
        steer[:, pairs.near] = mean
        steer[:, pairs.far] = mean
    if scale is not None:
        scale = scale.copy()
        scale[:, pairs.near] = scale[:, pairs.far]
    return dataclasses.replace(beams, steer_u=steer, power_scale=scale)


def check_noma_beams(beams: Beams, pairs: NomaPairs) -> None:
    """Raise ValueError unless ``beams`` forms one beam per pair: not ZF (it would null the partner), and the
    near user's steer_u and power_scale columns equal the far user's (see :func:`noma_beams`)."""
    if beams.kind == "zf":
        raise ValueError("NOMA pairs cannot use zero-forcing beams: ZF toward the far user would null the near "
                         "user who shares its beam (MODEL 12); use angle_mrt or csi_mrt")
    for name in ("steer_u", "power_scale"):
        arr = getattr(beams, name)
        if arr is None:
            continue
        differ = (arr[:, pairs.near] != arr[:, pairs.far]).any(axis=0)
        if differ.any():
            q = int(np.flatnonzero(differ)[0])
            raise ValueError(f"NOMA pair {q} (near {pairs.near[q]}, far {pairs.far[q]}): beams.{name} differs "
                             "between the two vehicles; one beam serves the pair (use noma_beams, MODEL 12)")


def noma_entry_terms(table: StreamTable, pairs: NomaPairs, n_vehicles: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per active entry (A,): (beam_slot int64, signal_share, self_share float64) for the SIC SINRs (MODEL 12).

    beam_slot is the slot of the stream whose beam carries the entry's data (the far user's for a near user).
    Γ = signal_share·S / (self_share·S + I + σ²): far user a_f and 1 − a_f, near user 1 − a_f and 0, unpaired
    1 and 0. Entries are RU-major with ascending vehicles (StreamTable), so the far user's entry on the same RU
    is found by binary search.
    """
    lead = np.arange(n_vehicles, dtype=np.int64)
    lead[pairs.near] = pairs.far
    key = table.ru * n_vehicles + table.veh
    beam_slot = table.slot.take(np.searchsorted(key, table.ru * n_vehicles + lead.take(table.veh)))
    signal_share = np.ones(n_vehicles)
    signal_share[pairs.far] = pairs.far_share
    signal_share[pairs.near] = 1.0 - pairs.far_share
    self_share = np.zeros(n_vehicles)
    self_share[pairs.far] = 1.0 - pairs.far_share
    return beam_slot, signal_share.take(table.veh), self_share.take(table.veh)


def pair_demand(demand_ru: np.ndarray, pairs: NomaPairs) -> np.ndarray:
    """Per-vehicle RU demand (V,) for a scheduler that must see each pair as one vehicle: the far user asks
    for max(d_near, d_far), the near user for 0. Follow the scheduler with :func:`pair_allocation`."""
    demand = np.array(demand_ru, dtype=np.int64, copy=True)
    demand[pairs.far] = np.maximum(demand[pairs.near], demand[pairs.far])
    demand[pairs.near] = 0
    return demand


def pair_allocation(alloc: Allocation, pairs: NomaPairs) -> Allocation:
    """The allocation in which each pair shares the union of its two vehicles' RUs (MODEL 12).

    Both vehicles must already have the same cluster as a set (OfdmaError otherwise); the near user takes the
    far user's cluster row. If ``alloc`` obeys the OFDMA rule the result obeys it with ``pairs`` declared: the
    two vehicles' RU sets were disjoint and nobody else used those RUs at those RSUs.
    """
    clusters = alloc.clusters.copy()
    rho = alloc.rho.copy()
    pairs.check(rho.shape[0])
    differ = (np.sort(clusters[pairs.near], axis=1) != np.sort(clusters[pairs.far], axis=1)).any(axis=1)
    if differ.any():
        q = int(np.flatnonzero(differ)[0])
        raise OfdmaError(f"NOMA pair {q} (near {pairs.near[q]}, far {pairs.far[q]}): serving clusters "
                         f"{clusters[pairs.near[q]].tolist()} and {clusters[pairs.far[q]].tolist()} differ")
    union = rho[pairs.near] | rho[pairs.far]
    rho[pairs.near] = union
    rho[pairs.far] = union
    clusters[pairs.near] = clusters[pairs.far]
    return Allocation(clusters, rho)
