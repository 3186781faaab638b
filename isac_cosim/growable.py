"""Per-row NumPy columns that grow on demand: the one store behind every per-vehicle and per-pair table.

Vehicles get stable integer indices (``sim.registry.VehicleRegistry``) and (CAV, target) pairs get rows
(``sim.perception.PairIndex``); the tables indexed by them only ever grow. :class:`GrowableColumns` holds named
columns of a common length, each with its own trailing shape, dtype and fill value, and doubles them when an index
beyond the end is used, so reads and writes stay array gathers and scatters.
"""

from __future__ import annotations

from dataclasses import dataclass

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

    def _alloc(self, n: int) -> None:
        for name, col in self._columns.items():
            new = np.full((n, *col.shape), col.fill, dtype=col.dtype)
            if self.capacity:
                new[: self.capacity] = getattr(self, name)
            setattr(self, name, new)
        self.capacity = n

    def ensure(self, index: np.ndarray | int) -> None:
        """Grow (doubling) so that every row in ``index`` exists."""
        top = int(np.max(index, initial=-1))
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
        self._table.ensure(index)
        return self._table.values[index]

    def set(self, index: np.ndarray, values: np.ndarray) -> None:
        self._table.ensure(index)
        self._table.values[index] = values
