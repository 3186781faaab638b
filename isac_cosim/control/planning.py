"""Short-term planning rules shared by heuristic and learned policies (MODEL 5, 12).

* :func:`leader_subscription` subscribes each CAV to the V2X broadcast of the nearest CAV ahead in its lane;
* :func:`budgeted` turns request priorities into requests β that fit the slot's RU-streams;
* :func:`items_per_ru` estimates how many items one RU carries to a CAV;
* :func:`default_radio_plan` derives RU demand and scheduler weights from the items each CAV expects and the
  HDVs requested: a CAV asks for enough RUs to carry its items at the rate its nearest RSU would give it alone,
  at most ``radio.comm_rus_max``; a requested HDV gets a sensing-only beam of ``radio.sense_rus`` RUs.
"""

from __future__ import annotations

import math

import numpy as np

from isac_cosim.sim.types import LongTermView, RadioPlan, ShortTermView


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


def budgeted(priority: np.ndarray, view: ShortTermView) -> np.ndarray:
    """Requests (n_cav, C) bool: the longest prefix of the pairs sorted by ``priority`` (descending; −inf or NaN =
    never) whose RU-streams fit: a pair costs ``radio.sense_rus`` streams if its HDV is not yet illuminated by an
    earlier pair and one stream if its CAV is not yet served."""
    cfg = view.config.radio
    valid = np.isfinite(priority) & (view.candidates.rows >= 0)
    pc, pk = np.nonzero(valid)
    out = np.zeros(priority.shape, bool)
    if pc.size == 0:
        return out
    order = np.argsort(-priority[pc, pk], kind="stable")
    pc, pk = pc[order], pk[order]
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
