"""The loop's public state within a long-term slot (what ``env/`` and other drivers read between phases).

:class:`CoSimulation` keeps one :class:`LongSlotState` per long-term slot τ: the policy's view, the stable vehicle
index of every snapshot row, the antenna positions and velocities the short-term slots extrapolate (MODEL 1), the
serving clusters (MODEL 5), the V2X items queued for the CAVs (:class:`Broadcasts`) and the rate of every vehicle in
the most recent short-term slot. Rows are the snapshot's rows; per-CAV arrays follow the view's CAV order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from isac_cosim.sim.types import LongTermView


@dataclass
class Broadcasts:
    """V2X items queued in one long-term slot (MODEL 5): item q is the state of the CAV at snapshot row ``rows[q]``
    for subscriber ``cav[q]`` (a position in the view's CAV order). An item stays ``open`` until a short-term slot
    delivers its subscriber's bundle.

    cav, rows: (Q,) int64; open: (Q,) bool; count: (n_cav,) int64 items queued per CAV; estimates: (Q, 6) the
    broadcast states at τ (exact position and velocity, the sender's acceleration command; ``perception.v2x_states``).
    """

    cav: np.ndarray
    rows: np.ndarray
    open: np.ndarray
    count: np.ndarray
    estimates: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))

    @classmethod
    def none(cls, n_cav: int) -> Broadcasts:
        """No items queued, for ``n_cav`` CAVs (a long-term slot without V2X subscriptions)."""
        z = np.zeros(0, np.int64)
        return cls(z, z, np.zeros(0, bool), np.zeros(n_cav, np.int64))

    @property
    def open_count(self) -> np.ndarray:
        """(n_cav,) items still undelivered per CAV."""
        if self.cav.size == 0:
            return np.zeros(self.count.size, np.int64)
        return np.bincount(self.cav[self.open], minlength=self.count.size)


@dataclass
class LongSlotState:
    """The loop's state in long-term slot τ (module docstring). Created by ``CoSimulation.prepare_long``;
    ``broadcasts`` is set by ``commit_long`` and ``rate_bps`` updated by every ``commit_short``.

    view:           the policy's :class:`LongTermView`
    vehicle_index:  (V,) int64 stable index of every snapshot row (``registry.VehicleRegistry``)
    antenna_pos_m:  (V, 3) antenna positions at τ (vehicle centre + ``radio.vehicle_antenna_height_m``)
    velocity_mps:   (V, 3) velocities at τ; slot t is at antenna_pos_m + velocity_mps·tδ (MODEL 1)
    clusters:       (V, C) int64 serving clusters, −1 padded (MODEL 5)
    broadcasts:     V2X items queued for the CAVs in this slot
    rate_bps:       (V,) each vehicle's downlink rate in the most recent short-term slot (0 if it had no RUs)
    candidate_last_s: (n_cav, C) time of each candidate pair's last knowledge update (−inf: none live), filled on
                    the first request for candidate ages in the slot and kept current by the deliveries (only
                    ISAC reports update a candidate within a long-term slot)
    """

    view: LongTermView
    vehicle_index: np.ndarray
    antenna_pos_m: np.ndarray
    velocity_mps: np.ndarray
    clusters: np.ndarray
    rate_bps: np.ndarray
    broadcasts: Broadcasts = field(default=None)  # type: ignore[assignment]
    candidate_last_s: np.ndarray | None = None

    def antenna_at(self, elapsed_s: float) -> np.ndarray:
        """(V, 3) extrapolated antenna positions ``elapsed_s`` after τ (MODEL 1)."""
        return self.antenna_pos_m + self.velocity_mps * elapsed_s
