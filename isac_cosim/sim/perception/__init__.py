"""Perception (MODEL 6, 7.3): what each CAV knows and what the network knows.

* :mod:`~isac_cosim.sim.perception.tracking` — batched constant-acceleration Kalman tracks (compiled kernels), the
  filter behind every track;
* :mod:`~isac_cosim.sim.perception.onboard` and :mod:`~isac_cosim.sim.perception.occlusion` — each CAV's own
  sensors: field of view, occlusion, noise, confirmation;
* :mod:`~isac_cosim.sim.perception.knowledge` — each CAV's tracks, fused from its sensors, ISAC reports and V2X;
* :mod:`~isac_cosim.sim.perception.network` — the network's tracks from the RSUs' detections;
* :mod:`~isac_cosim.sim.perception.pipeline` — :class:`Perception`, which composes them once per slot, and the
  lane-frame views of a CAV's knowledge (:func:`relative_to`, :func:`leader_view`), re-exported here.
"""

from isac_cosim.sim.perception.pipeline import (
    Perception,
    confidently_in_lane,
    in_lane_ahead,
    leader_view,
    relative_to,
    v2x_states,
)

__all__ = ["Perception", "confidently_in_lane", "in_lane_ahead", "leader_view", "relative_to", "v2x_states"]
