"""Per-row NumPy columns that grow on demand: the one store behind every per-vehicle and per-pair table.

Vehicles get stable integer indices (``sim.registry.VehicleRegistry``) and (CAV, target) pairs get rows
(:class:`PairIndex`); the tables indexed by them only ever grow. :class:`GrowableColumns` holds named
columns of a common length, each with its own trailing shape, dtype and fill value, and doubles them when an index
beyond the end is used, so reads and writes stay array gathers and scatters.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np


@dataclass(frozen=True)
class Column:
    """One column: per-row ``shape`` (() for a scalar), ``dtype`` and the ``fill`` of rows never written."""

    shape: tuple[int, ...] = ()
    dtype: type = np.float64
    fill: float | int | bool = 0.0


class GrowableColumns:
    """Named columns of one length, grown by doubling; each column is an attribute (an ndarray of (n, *shape)).

    >>> t = GrowableColumns({"time_s": Column(fill=-np.inf), "xy_m": Column((2,), fill=np.nan)}, capacity=4)
    >>> t.ensure(np.array([9]))
    >>> t.time_s.shape, t.xy_m.shape
    ((18,), (18, 2))

    Arrays are replaced when the table grows: read ``t.name`` after :meth:`ensure`, do not keep references.
    """

    def __init__(self, columns: dict[str, Column], capacity: int = 1024) -> None:
        self._columns = dict(columns)
        self.capacity = 0
        self._alloc(max(int(capacity), 1))

    if TYPE_CHECKING:
        def __getattr__(self, name: str) -> np.ndarray:
            """The columns are attributes set by :meth:`_alloc` (for the type checker: each one is an ndarray)."""

    def _alloc(self, n: int) -> None:
        for name, col in self._columns.items():
            new: np.ndarray = np.full((n, *col.shape), col.fill, dtype=col.dtype)
            if self.capacity:
                new[: self.capacity] = getattr(self, name)
            setattr(self, name, new)
        self.capacity = n

    def ensure(self, index: np.ndarray | int) -> None:
        """Grow (doubling) so that every row in ``index`` exists."""
        top = int(index) if isinstance(index, (int, np.integer)) else int(np.max(index, initial=-1))
        if top >= self.capacity:
            self._alloc(max(2 * self.capacity, top + 1))

    def reset(self, rows: np.ndarray) -> None:
        """Give ``rows`` back their fill values."""
        for name, col in self._columns.items():
            getattr(self, name)[rows] = col.fill


class IndexedValues:
    """One float per stable index, ``fill`` where never set (a one-column :class:`GrowableColumns`)."""

    def __init__(self, fill: float = 0.0, capacity: int = 1024) -> None:
        self._table = GrowableColumns({"values": Column(fill=fill)}, capacity)

    def get(self, index: np.ndarray) -> np.ndarray:
        """(n,) the values at the stable indices ``index`` (n,) (``fill`` where never set); grows as needed."""
        self._table.ensure(index)
        return self._table.values[index]

    def set(self, index: np.ndarray, values: np.ndarray) -> None:
        """Store ``values`` (n,) at the stable indices ``index`` (n,); grows as needed."""
        self._table.ensure(index)
        self._table.values[index] = values


class PairIndex:
    """Rows of (observer, target) pairs of stable vehicle indices, found with vectorised binary search.

    A pair is the int64 key ``observer << 32 | target``; ``keys`` is kept sorted so that :meth:`find` is one
    ``searchsorted`` for any number of pairs. Rows of dropped pairs are recycled.
    """

    def __init__(self) -> None:
        self.keys = np.empty(0, np.int64)
        self.rows = np.empty(0, np.int64)
        self.free: list[int] = []
        self.size = 0

    @staticmethod
    def key(observer: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The int64 key ``observer << 32 | target`` of each pair (broadcast shapes of the two index arrays)."""
        return (np.asarray(observer, np.int64) << 32) | np.asarray(target, np.int64)

    def find(self, keys: np.ndarray) -> np.ndarray:
        """Row of each key (−1 where absent)."""
        if self.keys.size == 0:
            return np.full(np.shape(keys), -1, np.int64)
        pos = np.minimum(np.searchsorted(self.keys, keys), self.keys.size - 1)
        return np.where(self.keys[pos] == keys, self.rows[pos], -1)

    def ensure(self, keys: np.ndarray) -> tuple[np.ndarray, int]:
        """Rows of the keys, creating missing ones; returns (rows, number of rows in use)."""
        rows = self.find(keys)
        absent = rows < 0
        if absent.any():
            missing = np.unique(keys[absent])
            n_reuse = min(len(self.free), missing.size)
            new = np.array(self.free[len(self.free) - n_reuse:][::-1] + list(range(self.size, self.size + missing.size
                                                                                     - n_reuse)), np.int64)
            del self.free[len(self.free) - n_reuse:]
            self.size += missing.size - n_reuse
            # both sorted and unique: new key i goes to position at[i] + i of the merged arrays
            place = np.searchsorted(self.keys, missing) + np.arange(missing.size)
            old = np.ones(self.keys.size + missing.size, bool)
            old[place] = False
            keys_all = np.empty(old.size, np.int64)
            rows_all = np.empty(old.size, np.int64)
            keys_all[place], rows_all[place] = missing, new
            keys_all[old], rows_all[old] = self.keys, self.rows
            self.keys, self.rows = keys_all, rows_all
            rows[absent] = new[np.searchsorted(missing, keys[absent])]
        return rows, self.size

    def drop(self, gone: np.ndarray) -> np.ndarray:
        """Remove the pairs where ``gone`` (aligned with ``keys``) is True; returns their rows."""
        rows = self.rows[gone]
        self.free.extend(rows.tolist())
        self.keys, self.rows = self.keys[~gone], self.rows[~gone]
        return rows

    def drop_vehicles(self, index: np.ndarray) -> np.ndarray:
        """Remove every pair whose observer or target is in ``index``; returns their rows."""
        if self.keys.size == 0 or index.size == 0:
            return np.empty(0, np.int64)
        return self.drop(np.isin(self.keys >> 32, index) | np.isin(self.keys & 0xFFFFFFFF, index))
