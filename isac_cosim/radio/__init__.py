"""Pure, batched ISAC radio layer (MODEL 2–6, 11): geometry, arrays, channel, beams, OFDMA allocation,
joint-transmission SINR and rate, echo SNR, Cramér–Rao bounds, detection, noisy estimates and fusion.

Entry point: :func:`evaluate_slot`. Imports nothing from traffic, env, agents or recording.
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
