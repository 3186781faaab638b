"""Pure, batched ISAC radio layer (MODEL 2–6, 11): geometry, arrays, channel, beams, OFDMA allocation,
joint-transmission SINR and rate, echo SNR, Cramér–Rao bounds, detection, noisy estimates and fusion.

One short-term slot::

    clusters = serving_clusters(rsu_pos_m, veh_pos_m, config.cluster_size)          # per long-term slot
    scheduler = make_scheduler(config.scheduler, config.ru_pattern)                   # once, stateful
    alloc = scheduler.schedule(demand_ru, clusters, n_rsus, config.n_resource_units, weight=w, veh_keys=ids)
    geom = SlotGeometry(rsu_pos_m, rsu_axis, veh_pos_m, veh_vel_mps, is_cav)
    outcome = evaluate_slot(geom, angle_mrt(predicted_u), alloc, config, rng)        # RadioOutcome

Modules: geometry (MODEL 2), array and channel (MODEL 4), beams (MODEL 4, 12), allocation and comms (MODEL 5),
sensing (MODEL 6), slot (the entry point), reference (plain-loop reference), probe (MODEL 11).
Imports nothing from traffic, env, agents or recording.
"""

from isac_cosim.radio.allocation import (Allocation, OfdmaError, RequestWeightedScheduler, RoundRobinScheduler,
                                         Scheduler, make_scheduler, serving_clusters, validate_allocation)
from isac_cosim.radio.beams import Beams, angle_mrt, csi_mrt, make_beams, project_power, raw_beams, zero_forcing
from isac_cosim.radio.comms import deliverable_items, delivers
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry
from isac_cosim.radio.slot import RadioOutcome, evaluate_slot

__all__ = [
    "Allocation", "Beams", "OfdmaError", "RadioOutcome", "RequestWeightedScheduler", "RoundRobinScheduler",
    "Scheduler", "SlotGeometry", "angle_mrt", "csi_mrt", "deliverable_items", "delivers", "evaluate_slot",
    "make_beams", "make_scheduler", "pair_geometry", "project_power", "raw_beams", "serving_clusters",
    "validate_allocation", "zero_forcing",
]
