"""Pure, batched ISAC radio layer (MODEL 2–6, 11): geometry, arrays, channel, beams, OFDMA allocation,
joint-transmission SINR and rate, echo SNR, Cramér–Rao bounds, detection, noisy estimates and fusion.

One short-term slot::

    clusters = serving_clusters(rsu_pos_m, veh_pos_m, config.cluster_size)          # per long-term slot
    scheduler = make_scheduler(config.scheduler, config.ru_pattern)                   # once, stateful
    alloc = scheduler.schedule(demand_ru, clusters, n_rsus, config.n_resource_units, weight=w, veh_keys=ids)
    geom = SlotGeometry(rsu_pos_m, rsu_axis, veh_pos_m, veh_vel_mps, is_cav)
    outcome = evaluate_slot(geom, angle_mrt(predicted_u), alloc, config, rng)        # RadioOutcome

The MODEL 12 benchmarks run on the same slot through two optional arguments::

    outcome = evaluate_slot(geom, beams, alloc, config, rng, overlay=SensingOverlay(...))   # liu_lite
    outcome = evaluate_slot(geom, noma_beams(beams, pairs), pair_allocation(alloc, pairs), config, rng,
                            noma=pairs)                                                     # dou_lite

Modules: geometry (MODEL 2), array and channel (MODEL 4), beams (MODEL 4, 12), allocation and comms (MODEL 5),
sensing (MODEL 6), overlay (MODEL 12 liu_lite: sensing beams, closed-form power split), noma (MODEL 12 dou_lite:
NOMA pairs with SIC), mi_schedule (MODEL 12 dou_lite: sensing MI and schedule), slot (the entry point),
reference (plain-loop reference), probe (MODEL 11). Imports nothing from traffic, env, agents or recording.
"""

from isac_cosim.radio.allocation import (
    Allocation,
    OfdmaError,
    RequestWeightedScheduler,
    RoundRobinScheduler,
    Scheduler,
    make_scheduler,
    serving_clusters,
    validate_allocation,
)
from isac_cosim.radio.beams import Beams, angle_mrt, csi_mrt, make_beams, project_power, raw_beams, zero_forcing
from isac_cosim.radio.comms import deliverable_items, delivers
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry
from isac_cosim.radio.mi_schedule import dou_schedule, rus_needed_for_mi, sensing_mi_bits
from isac_cosim.radio.noma import (
    NomaPairs,
    noma_beams,
    noma_candidates,
    noma_far_share,
    pair_allocation,
    pair_demand,
    rate_sinr_target,
    sic_sinrs,
)
from isac_cosim.radio.overlay import SensingOverlay, liu_power_split, liu_share
from isac_cosim.radio.slot import RadioOutcome, evaluate_slot

__all__ = [
    "Allocation", "Beams", "NomaPairs", "OfdmaError", "RadioOutcome", "RequestWeightedScheduler",
    "RoundRobinScheduler", "Scheduler", "SensingOverlay", "SlotGeometry", "angle_mrt", "csi_mrt",
    "deliverable_items", "delivers", "dou_schedule", "evaluate_slot", "liu_power_split", "liu_share", "make_beams",
    "make_scheduler", "noma_beams", "noma_candidates", "noma_far_share", "pair_allocation", "pair_demand",
    "pair_geometry", "project_power", "rate_sinr_target", "raw_beams", "rus_needed_for_mi", "sensing_mi_bits",
    "serving_clusters", "sic_sinrs", "validate_allocation", "zero_forcing",
]
