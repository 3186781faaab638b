"""The agent pool of the RL environment: which CAV each CAV slot is, and which vehicles each RSU observes and steers.

CAV slots (:class:`CavSlots`). ``cav_0 … cav_{N−1}`` are bound to SUMO ids when CAVs are first seen (in the order of
the view, i.e. of departure) and released for good when they arrive; a released slot is never reused within an
episode. CAVs that find no free slot stay unbound (the base policy drives them).

RSU slots (:class:`Served`). Each RSU observes and steers at most S = :data:`SERVED_SLOTS` vehicles: those it served
in the previous short-term slot, most RUs first (:meth:`Served.remember`), carried over to the next long-term
slot's snapshot rows by stable vehicle index (:meth:`Served.carry_over`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

SERVED_SLOTS = 8
"""S, vehicles per RSU observation/action."""


class CavSlots:
    """N CAV slots over one episode (module docstring). Arrays (N,) by slot."""

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self.alive = np.zeros(self.n, bool)
        """(N,) the slot is bound and its vehicle in the network."""
        self.done = np.zeros(self.n, bool)
        """(N,) the slot's vehicle has left the network (the slot is released for good)."""
        self.reset()

    def reset(self) -> None:
        self.vehicle: list[str | None] = [None] * self.n
        """The SUMO id bound to each slot (None: never bound)."""
        self.slot_of: dict[str, int] = {}
        self.alive[:] = False
        self.done[:] = False
        self.of_view = np.zeros(0, np.int64)
        """(n_cav,) the slot of each CAV of the last bound view, −1 where it has none."""
        self.unbound = 0
        """CAVs of the last bound view without a slot."""
        self._next = 0

    def bind(self, cav_ids: Sequence[str]) -> np.ndarray:
        """Bind the newly seen CAVs of a view to free slots; sets :attr:`of_view`; returns the new slots."""
        new = []
        for vid in cav_ids:
            if vid not in self.slot_of and self._next < self.n:
                slot = self._next
                self._next += 1
                self.slot_of[vid] = slot
                self.vehicle[slot] = vid
                self.alive[slot] = True
                new.append(slot)
        self.of_view = np.array([self.slot_of.get(v, -1) for v in cav_ids], np.int64)
        self.unbound = int(np.count_nonzero(self.of_view < 0))
        return np.asarray(new, np.int64)

    def release(self, arrived: Sequence[str]) -> np.ndarray:
        """Release the slots of the CAVs that arrived; returns those slots."""
        gone = [self.slot_of[v] for v in arrived if v in self.slot_of and self.alive[self.slot_of[v]]]
        slots = np.asarray(gone, np.int64)
        self.alive[slots] = False
        self.done[slots] = True
        return slots


@dataclass(frozen=True)
class Served:
    """The vehicles each RSU observes and steers (at most S each), packed and sorted by (owner, slot)."""

    owner: np.ndarray
    """(n,) RSU index."""
    slot: np.ndarray
    """(n,) position in the RSU's observation/action, 0 … S−1."""
    rows: np.ndarray
    """(n,) snapshot rows of the current long-term slot."""
    index: np.ndarray
    """(n,) stable vehicle indices (to carry the rows over to the next long-term slot)."""
    sinr_db: np.ndarray
    """(n,) mean SINR per RU in the slot that served it [dB]."""
    rus: np.ndarray
    """(n,) RUs it got in that slot."""

    @classmethod
    def empty(cls) -> Served:
        """No vehicle served (the state before the first short-term slot)."""
        z = np.zeros(0, np.int64)
        return cls(z, z, z, z, np.zeros(0), np.zeros(0))

    def take(self, keep: np.ndarray, rows: np.ndarray, n_rsu: int) -> Served:
        """The entries ``keep`` (order kept) with new ``rows``; slots renumbered and capped at S per RSU."""
        owner = self.owner[keep]
        start = np.searchsorted(owner, np.arange(n_rsu))
        slot = np.arange(owner.size) - start[owner] if owner.size else owner
        cap = slot < SERVED_SLOTS
        return Served(owner[cap], slot[cap], np.asarray(rows)[cap], self.index[keep][cap], self.sinr_db[keep][cap],
                      self.rus[keep][cap])

    def carry_over(self, vehicle_index: np.ndarray, n_rsu: int) -> Served:
        """The lists on the rows of a new long-term slot (``vehicle_index`` (V,): its stable index of every row):
        vehicles that left are dropped, the later ones move up."""
        vidx = vehicle_index
        order = np.argsort(vidx, kind="stable")
        pos = np.minimum(np.searchsorted(vidx, self.index, sorter=order), max(vidx.size - 1, 0))
        keep = (vidx[order[pos]] == self.index) if vidx.size else np.zeros(self.index.size, bool)
        return self.take(keep, order[pos[keep]], n_rsu)

    @classmethod
    def remember(cls, alloc, active: np.ndarray, outcome, vehicle_index: np.ndarray,
                 n_rsu: int) -> Served:
        """What each RSU served in a short-term slot (``ShortSlotRecord``: its ``allocation``, ``veh_rows``,
        ``outcome``; ``vehicle_index`` of its long-term slot), most RUs first, ties by row."""
        n_ru = alloc.rho.sum(axis=1)
        cl = alloc.clusters
        first = cl >= 0
        for j in range(1, cl.shape[1]):  # an RSU listed twice in a cluster serves the vehicle once
            first[:, j] &= (cl[:, :j] != cl[:, j:j + 1]).all(axis=1)
        a_idx, l_idx = np.nonzero(first & (n_ru > 0)[:, None])
        owner = cl[a_idx, l_idx]
        order = np.lexsort((a_idx, -n_ru[a_idx], owner))
        a_idx, owner = a_idx[order], owner[order]
        if active.size:
            sinr_sum = np.nansum(outcome.sinr, axis=1)
            sinr_db = 10 * np.log10(np.maximum(sinr_sum / np.maximum(n_ru, 1), 1e-12))
        else:
            sinr_db = np.zeros(0)
        rows = active[a_idx]
        full = cls(owner, np.zeros(owner.size, np.int64), rows, vehicle_index[rows], sinr_db[a_idx],
                   n_ru[a_idx].astype(float))
        return full.take(np.ones(owner.size, bool), rows, n_rsu)


__all__ = ["CavSlots", "SERVED_SLOTS", "Served"]
