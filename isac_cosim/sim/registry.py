"""Stable integer indices for SUMO vehicle ids (used by schedulers' fairness state and by the MCAP log)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np


class VehicleRegistry:
    """Hands out an integer index per SUMO id, in order of first appearance; indices are never reused."""

    def __init__(self) -> None:
        self._index: dict[str, int] = {}
        self.ids: list[str] = []
        self.new: list[tuple[int, str]] = []
        """(index, SUMO id) pairs registered since the last :meth:`take_new` (for the log's registry channel)."""

    def indices(self, vehicle_ids: Sequence[str] | Iterable[str]) -> np.ndarray:
        """(n,) int64 stable index of each SUMO id; ids seen for the first time get the next indices (and are
        queued for :meth:`take_new`)."""
        idx = self._index
        out = []
        for vid in vehicle_ids:
            i = idx.get(vid)
            if i is None:
                i = idx[vid] = len(self.ids)
                self.ids.append(vid)
                self.new.append((i, vid))
            out.append(i)
        return np.asarray(out, dtype=np.int64)

    def take_new(self) -> list[tuple[int, str]]:
        """The (index, SUMO id) pairs registered since the last call, and forget them."""
        new, self.new = self.new, []
        return new

    def __len__(self) -> int:
        return len(self.ids)
