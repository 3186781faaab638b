"""Short-term planning rules shared by heuristic and learned policies (MODEL 5, 12).

* :func:`leader_subscription` subscribes each CAV to the V2X broadcast of the nearest CAV ahead in its lane;
* :func:`budgeted` turns request priorities into requests β that fit the slot's RU-streams;
* :func:`top_per_cav` takes each CAV's highest priorities; :func:`request_cap` reads ``control.request_budget``, the
  cap on items per CAV per short-term slot that every ordering applies (MODEL 8);
* :func:`not_refreshed` is the refresh rule of MODEL 8: a candidate refreshed earlier in this long-term slot is not
  asked for again (masked before the policy picks its items);
* :func:`items_per_ru` estimates how many items one RU carries to a CAV;
* :func:`default_radio_plan` derives RU demand and scheduler weights from the items each CAV expects and the
  HDVs requested: a CAV asks for enough RUs to carry its items at the rate its nearest RSU would give it alone,
  at most ``radio.comm_rus_max``; a requested HDV gets a sensing-only beam of ``radio.sense_rus`` RUs.
"""

from __future__ import annotations

import math

import numpy as np

from isac_cosim.config import Config
from isac_cosim.sim.types import LongTermView, RadioPlan, ShortTermView

REFRESH_TOLERANCE_S = 1e-9
"""Ages within this of t·δ count as refreshed in this long-term slot (float round-off of the slot times)."""


def request_cap(config: Config) -> int | None:
    """``control.request_budget`` as items per CAV per short-term slot; None for ``auto`` (each ordering's own rule:
    what the RUs carry)."""
    budget = config.control.request_budget
    return None if budget == "auto" else int(budget)


def not_refreshed(view: ShortTermView) -> np.ndarray:
    """(n_cav, C) bool: the candidates a CAV may still ask for in short-term slot t (MODEL 8 refresh rule). Within a
    long-term slot SUMO does not step (MODEL 1), so a report delivered in slot t' < t (age ≤ t·δ) carries what slot t
    would sense again."""
    if view.slot_index == 0:
        return np.ones(view.candidates.rows.shape, bool)
    return view.candidate_age_s > view.slot_index * view.short_slot_s + REFRESH_TOLERANCE_S


def top_per_cav(priority: np.ndarray, k: int = 1) -> np.ndarray:
    """(n_cav, C) bool: each CAV's ``k`` highest-priority candidates (−inf/NaN = never; ties: the lower column, i.e.
    the nearer candidate)."""
    p = np.where(np.isnan(priority), -np.inf, priority)
    out = np.zeros(p.shape, bool)
    if p.size == 0 or k <= 0:
        return out
    if k == 1:
        has = np.isfinite(p).any(axis=1)
        out[np.flatnonzero(has), np.argmax(p, axis=1)[has]] = True
        return out
    order = np.argsort(-p, axis=1, kind="stable")[:, :k]
    rows = np.repeat(np.arange(p.shape[0]), order.shape[1])
    cols = order.ravel()
    ok = np.isfinite(p[rows, cols])
    out[rows[ok], cols[ok]] = True
    return out


def leader_subscription(view: LongTermView) -> np.ndarray:
    """(n_cav, B) bool: each CAV receives the broadcast of the nearest CAV ahead in its lane, if there is one (column
    0 of ``LongTermView.cav_broadcast_rows``)."""
    bc = view.cav_broadcast_rows
    sub = np.zeros(bc.shape, bool)
    if bc.shape[1]:
        sub[:, 0] = bc[:, 0] >= 0
    return sub


def items_per_ru(view: ShortTermView, rows: np.ndarray) -> np.ndarray:
    """Items of ``radio.bsm_bytes`` one RU carries in a slot to each CAV at ``rows`` (n,), from the free-space
    SNR of its nearest RSU alone (MODEL 3–5: |α|²·M·P_r/K / σ²_RU; no interference, no joint-transmission gain)."""
    cfg = view.config.radio
    if view.clusters.shape[1] == 0:
        return np.zeros(rows.size)
    near = view.clusters[rows, 0]
    d = np.linalg.norm(view.veh_pos_m[rows] - view.rsu_pos_m[near], axis=1)
    snr = (cfg.wavelength_m / (4 * math.pi * d)) ** 2 * cfg.n_antennas * cfg.rsu_power_w / cfg.n_resource_units
    snr /= cfg.noise_ru_w
    bits = cfg.ru_bandwidth_hz * np.log2(1.0 + snr) * view.short_slot_s
    return np.floor(bits / (8 * cfg.bsm_bytes))


def stream_capacity(view: ShortTermView) -> int:
    """RU-streams of a slot: K per RSU, each request stream occupying a whole cluster (MODEL 5 OFDMA rule)."""
    cfg = view.config.radio
    n_rsu = view.rsu_pos_m.shape[0]
    return cfg.n_resource_units * n_rsu // max(min(cfg.cluster_size, n_rsu), 1)


def budgeted(priority: np.ndarray, view: ShortTermView, per_cav: int | None = None) -> np.ndarray:
    """Requests (n_cav, C) bool: the longest prefix of the pairs sorted by ``priority`` (descending; −inf or NaN =
    never) whose RU-streams fit: a pair costs ``radio.sense_rus`` streams if its HDV is not yet illuminated by an
    earlier pair and one stream if its CAV is not yet served. ``per_cav``: at most this many pairs of one CAV (its
    highest; ``control.request_budget``), None = no cap."""
    cfg = view.config.radio
    valid = np.isfinite(priority) & (view.candidates.rows >= 0)
    pc, pk = np.nonzero(valid)
    out = np.zeros(priority.shape, bool)
    if pc.size == 0:
        return out
    order = np.argsort(-priority[pc, pk], kind="stable")
    pc, pk = pc[order], pk[order]
    if per_cav is not None:
        by_cav = np.argsort(pc, kind="stable")
        first = np.searchsorted(pc[by_cav], pc[by_cav], side="left")
        rank = np.empty(pc.size, np.int64)
        rank[by_cav] = np.arange(pc.size) - first
        pc, pk = pc[rank < per_cav], pk[rank < per_cav]
    hdv = view.candidates.rows[pc, pk]
    first_hdv = np.zeros(pc.size, bool)
    first_hdv[np.unique(hdv, return_index=True)[1]] = True
    first_cav = np.zeros(pc.size, bool)
    first_cav[np.unique(pc, return_index=True)[1]] = True
    cost = first_hdv * cfg.sense_rus + first_cav * 1
    take = np.cumsum(cost) <= stream_capacity(view)
    out[pc[take], pk[take]] = True
    return out


def default_radio_plan(view: ShortTermView, requests: np.ndarray, beam: str | None = None) -> RadioPlan:
    """RU demand and weights for the CAVs' items (pending broadcasts + requested reports) and the requested HDVs."""
    cfg = view.config.radio
    n_veh = view.snapshot.n_vehicles
    demand = np.zeros(n_veh, np.int64)
    weight = np.zeros(n_veh)
    n_items = view.pending_items + requests.sum(axis=1)
    cav = np.flatnonzero(n_items > 0)
    if cav.size:
        rows = view.cav_rows[cav]
        per_ru = items_per_ru(view, rows)
        demand[rows] = np.minimum(np.ceil(n_items[cav] / np.maximum(per_ru, 1)), cfg.comm_rus_max)
        weight[rows] = n_items[cav]
    rc, rk = np.nonzero(requests)
    if rc.size:
        targets = view.candidates.rows[rc, rk]
        demand[targets] = cfg.sense_rus
        np.add.at(weight, targets, 1.0)
    items = np.zeros(n_veh)
    items[view.cav_rows] = n_items
    return RadioPlan(demand, weight, beam=beam or cfg.beam, items=items)
