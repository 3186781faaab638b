"""The interface every traffic backend offers (libsumo in ``sumo.py``, a SUMO-free fake in ``fake.py``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from isac_cosim.traffic.snapshot import TrafficSnapshot


class TrafficBackend(Protocol):
    """Steps traffic once per long-term slot and applies CAV motion (MODEL 1, 7)."""

    step_length_s: float
    """Δ, the long-term slot [s]."""

    lateral_enabled: bool
    """Whether lateral shifts reach the vehicles (SUMO's sublane model is on)."""

    def start(self) -> TrafficSnapshot:
        """Start the simulation (after any warm-up) and return the first snapshot."""

    def step(self) -> TrafficSnapshot:
        """Advance one long-term slot and return the new snapshot, with the events of the step."""

    def apply(self, vehicle_ids: Sequence[str], speed_mps: np.ndarray, lateral_shift_m: np.ndarray) -> None:
        """Drive these CAVs during the next step: target longitudinal speed (n,) and lateral shift (n,)."""

    def finished(self) -> bool:
        """True when no vehicles are left and none are expected."""

    def close(self) -> None:
        """Release the simulation."""
