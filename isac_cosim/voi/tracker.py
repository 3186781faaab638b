"""Rolling sample windows per (CAV, candidate) pair and their VoI scores (MODEL 8).

A :class:`VoITracker` serves one prediction target. The co-simulation keeps two: a long-term one
(y = predecessor's next control (u, α), called once per long-term slot) and a short-term one (y = own next
(e, ẽ), called once per short-term slot). Each call to :meth:`VoITracker.observe` passes, for many pairs at
once, the CAV's own state x_v, the candidate's state x_c and the target observed *now*. The target closes the
sample whose features were passed at the previous call for the same pair,

    sample(t) = (x_v(t−1), x_c(t−1), y(t)),

and the features of this call are kept as pending. A pair missing from a call breaks its chain: no sample is
formed across the gap. Each pair keeps its F most recent samples in a ring buffer (one preallocated row per
pair; rows of forgotten or evicted pairs are recycled). Pairs are keyed by SUMO ids (str).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import repeat
from typing import TYPE_CHECKING

import numpy as np

from isac_cosim.errors import ConfigError
from isac_cosim.voi.compact import select_by_threshold
from isac_cosim.voi.estimator import METHODS, estimate_blocks, holdout_split, min_fit_samples

if TYPE_CHECKING:
    from isac_cosim.config import VoIConfig

PairKey = tuple[str, str]
"""(CAV id, candidate id)."""

_NO_CALL = -2


class VoITracker:
    """Sample windows and cached VoI(c → v) estimates for many (CAV, candidate) pairs (MODEL 8).

    Parameters
    ----------
    own_dim, cand_dim, target_dim : d_x (may be 0), d_c, d_y of the samples.
    window : F, samples kept per pair (ring buffer).
    holdout, ridge, method, bias_correction : passed to the estimator (:mod:`isac_cosim.voi.estimator`).
    min_samples : pairs with fewer samples get NaN scores. Raised, if needed, to the smallest window the
        estimator can use (``min_samples_effective``).
    evict_after : a pair that has not been observed for this many consecutive calls is dropped and its row
        recycled. Each row holds (F + 1)·(d_x + d_c + d_y + 1) float64 (17.7 kB at F = 200, d = 10), so this
        bounds the memory held for pairs that went out of range.
    capacity : initial number of pair rows (grows by doubling).

    Calls with the same id lists as the previous call (equal content) reuse its id → row mapping, so the steady
    state costs no dict lookups.
    """

    def __init__(self, own_dim: int, cand_dim: int, target_dim: int, *, window: int = 200, holdout: float = 0.5,
                 ridge: float = 1e-3, method: str = "mi", min_samples: int = 16, evict_after: int = 50,
                 bias_correction: bool = True, capacity: int = 256) -> None:
        if own_dim < 0 or cand_dim < 1 or target_dim < 1:
            raise ValueError(f"need own_dim ≥ 0, cand_dim ≥ 1, target_dim ≥ 1; got {own_dim}, {cand_dim}, "
                             f"{target_dim}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if not 0.0 < holdout < 1.0:
            raise ValueError(f"holdout must be in (0, 1), got {holdout}")
        self.own_dim, self.cand_dim, self.target_dim = own_dim, cand_dim, target_dim
        self.window = int(window)
        self.holdout, self.ridge, self.method, self.bias_correction = holdout, ridge, method, bias_correction
        if evict_after < 1:
            raise ValueError(f"evict_after must be ≥ 1, got {evict_after}")
        self.evict_after = int(evict_after)
        sizes = np.arange(self.window + 1)
        n_fit, n_hold = holdout_split(sizes, holdout)
        usable = sizes[(n_fit >= min_fit_samples(own_dim, cand_dim, method)) & (n_hold >= 2)]
        if usable.size == 0:
            raise ValueError(f"a window of {self.window} samples is too small for d_x = {own_dim}, d_c = {cand_dim}"
                             f" with holdout {holdout} (the fit part needs ≥ "
                             f"{min_fit_samples(own_dim, cand_dim, method)} samples)")
        self.min_samples_effective = max(int(min_samples), int(usable[0]))
        self._feature_dim = own_dim + cand_dim
        self._stride = self.window + 1
        self._calls = 0
        self._row_of: dict[PairKey, int] = {}
        self._key_of: list[PairKey | None] = []
        self._free: list[int] = []
        self._rows_of_cav: dict[str, set[int]] = {}
        self._rows_of_cand: dict[str, set[int]] = {}
        self._layout = 0
        self._last_lookup: tuple[int, list[str], list[str], np.ndarray] | None = None
        self._capacity = 0
        self._grow(max(int(capacity), 1))

    @classmethod
    def from_config(cls, config: VoIConfig, own_dim: int, cand_dim: int, target_dim: int,
                    **overrides: object) -> VoITracker:
        """A tracker with ``window``, ``holdout``, ``ridge``, ``estimator`` and ``min_samples`` of ``config``."""
        kwargs: dict[str, object] = dict(window=config.window, holdout=config.holdout, ridge=config.ridge,
                                         method=config.estimator, min_samples=config.min_samples)
        kwargs.update(overrides)
        try:
            return cls(own_dim, cand_dim, target_dim, **kwargs)  # type: ignore[arg-type]
        except ValueError as exc:
            raise ConfigError(f"voi.window: {exc}") from None

    # ------------------------------------------------------------------------------------------ updates
    def observe(self, cav_ids: Sequence[str], cand_ids: Sequence[str], own: np.ndarray | None, cand: np.ndarray,
                target_now: np.ndarray) -> None:
        """Record one call (one long-term or short-term slot) for P pairs.

        Parameters
        ----------
        cav_ids, cand_ids : P SUMO ids each; pair p is (cav_ids[p], cand_ids[p]); pairs must be distinct.
        own : (P, d_x) float — x_v(t) of each pair's CAV (None when d_x = 0).
        cand : (P, d_c) float — x_c(t).
        target_now : (P, d_y) float — y(t): completes the sample (x_v(t−1), x_c(t−1), y(t)) of pairs that were
            also observed at the previous call. Samples with a non-finite entry are not stored.
        """
        n_pairs = len(cav_ids)
        own = np.zeros((n_pairs, 0)) if own is None else np.asarray(own, dtype=np.float64)
        cand = np.asarray(cand, dtype=np.float64)
        target_now = np.asarray(target_now, dtype=np.float64)
        self._check_shape("own", own, (n_pairs, self.own_dim))
        self._check_shape("cand", cand, (n_pairs, self.cand_dim))
        self._check_shape("target_now", target_now, (n_pairs, self.target_dim))
        rows = self._rows(cav_ids, cand_ids, create=True)
        if n_pairs and np.bincount(rows, minlength=1).max() > 1:
            raise ValueError("observe: the same (CAV, candidate) pair appears twice in one call")
        call = self._calls
        pending = self._pending[rows]
        closes = self._pending_call[rows] == call - 1
        if not (np.isfinite(target_now).all() and np.isfinite(pending).all()):
            closes &= np.isfinite(target_now).all(axis=1) & np.isfinite(pending).all(axis=1)
        if closes.all():
            self._append(rows, pending, target_now)
        elif closes.any():
            self._append(rows[closes], pending[closes], target_now[closes])
        self._pending[rows, :self.own_dim] = own
        self._pending[rows, self.own_dim:] = cand
        self._pending_call[rows] = call
        self._calls = call + 1
        stale = np.flatnonzero(self._active & (self._pending_call < call + 1 - self.evict_after))
        if stale.size:
            self._release(stale.tolist())

    def forget(self, cav_id: str) -> int:
        """Drop every pair of CAV ``cav_id`` (e.g. it left the network); returns the number dropped."""
        rows = list(self._rows_of_cav.get(cav_id, ()))
        self._release(rows)
        return len(rows)

    def forget_candidate(self, cand_id: str) -> int:
        """Drop every pair with candidate ``cand_id``; returns the number dropped."""
        rows = list(self._rows_of_cand.get(cand_id, ()))
        self._release(rows)
        return len(rows)

    # ------------------------------------------------------------------------------------------ queries
    def scores(self, cav_ids: Sequence[str], cand_ids: Sequence[str], *, refresh: bool = True
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """VoI(c → v) of P pairs on their stored windows (MODEL 8).

        With ``refresh=False`` nothing is re-estimated: each pair gets its last estimate (NaN if it never had one),
        which lets a caller add samples every slot but re-estimate less often.

        Returns
        -------
        bits : (P,) float64 [bit], NaN for unknown pairs and pairs with fewer than ``min_samples_effective``.
        stderr : (P,) float64 [bit], NaN where ``bits`` is.
        n_samples : (P,) int64 samples in each pair's window (0 for unknown pairs).

        Estimates are cached per pair and recomputed only for pairs that gained samples since.
        """
        rows = self._rows(cav_ids, cand_ids, create=False)
        known = rows >= 0
        safe_rows = np.where(known, rows, 0)
        n_samples = np.where(known, np.minimum(self._count[safe_rows], self.window), 0)
        ready = known & (n_samples >= self.min_samples_effective)
        ready_rows = rows[ready]
        if not refresh:
            ready = known & (self._cached_version[safe_rows] > 0)
            todo = ready_rows[:0]
        else:
            todo = np.unique(ready_rows[self._count[ready_rows] != self._cached_version[ready_rows]])
        if todo.size:
            bits, stderr = self._estimate(todo)
            self._cached_bits[todo] = bits
            self._cached_stderr[todo] = stderr
            self._cached_version[todo] = self._count[todo]
        bits = np.where(ready, self._cached_bits[safe_rows], np.nan)
        stderr = np.where(ready, self._cached_stderr[safe_rows], np.nan)
        return bits, stderr, n_samples

    def select(self, cav_ids: Sequence[str], cand_ids: Sequence[str],
               threshold_bits: float | np.ndarray) -> np.ndarray:
        """ŝ_v membership, VoI(c → v) ≥ DL_th, for P pairs (MODEL 8); (P,) bool, False without an estimate.

        ``threshold_bits`` is DL_th [bit]: a scalar or one value per pair (P,) (e.g. an agent's action).
        """
        bits, _, _ = self.scores(cav_ids, cand_ids)
        return select_by_threshold(bits, threshold_bits)

    def window_samples(self, cav_id: str, cand_id: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stored window of one pair, oldest first: own (n, d_x), cand (n, d_c), target (n, d_y)."""
        row = self._row_of.get((cav_id, cand_id))
        if row is None:
            empty = np.zeros((0, self._feature_dim + self.target_dim))
            return empty[:, :self.own_dim], empty[:, self.own_dim:self._feature_dim], empty[:, self._feature_dim:]
        count = int(self._count[row])
        pos = (count - min(count, self.window) + np.arange(min(count, self.window))) % self.window
        samples = (self._data[row, pos] + self._reference[row])[:, :-1]
        return samples[:, :self.own_dim], samples[:, self.own_dim:self._feature_dim], samples[:, self._feature_dim:]

    def pairs(self) -> list[PairKey]:
        """Keys of the pairs currently held."""
        return list(self._row_of)

    def __len__(self) -> int:
        return len(self._row_of)

    @property
    def capacity(self) -> int:
        """Pair rows allocated (held pairs + recyclable rows)."""
        return self._capacity

    # ------------------------------------------------------------------------------------------ internals
    def _append(self, rows: np.ndarray, features: np.ndarray, target: np.ndarray) -> None:
        """Write samples [features | target | 1] (k rows) at the ring heads of ``rows`` (k,)."""
        count = self._count[rows]
        sample = np.empty((rows.size, self._data.shape[2]))
        sample[:, :self._feature_dim] = features
        sample[:, self._feature_dim:-1] = target
        sample[:, -1] = 1.0
        first = count == 0
        if first.any():
            self._reference[rows[first], :-1] = sample[first, :-1]
        self._data[rows, count % self.window] = sample - self._reference[rows]
        self._count[rows] = count + 1

    def _estimate(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Batched estimator on the windows of ``rows`` (one gather: zero-padded fit block, then held-out block)."""
        count = self._count[rows]
        n = np.minimum(count, self.window)
        n_fit, n_hold = holdout_split(n, self.holdout)
        fit_width, hold_width = int(n_fit.max()), int(n_hold.max())
        column = np.arange(fit_width + hold_width)
        oldest = ((count - n) % self.window)[:, None]
        uniform = n_fit.min() == fit_width and n_hold.min() == hold_width
        if uniform:
            pos = oldest + column
        else:
            rank = np.where(column < fit_width, column, column - fit_width + n_fit[:, None])
            pos = oldest + np.minimum(rank, self.window - 1)
        pos -= self.window * (pos >= self.window)
        if not uniform:
            pos[(column < fit_width) & (column >= n_fit[:, None])] = self.window
        pos += (rows * self._stride)[:, None]
        blocks = np.take(self._data.reshape(-1, self._data.shape[2]), pos, axis=0)
        return estimate_blocks(blocks[:, :fit_width], blocks[:, fit_width:], n_hold, self.own_dim, self.cand_dim,
                               ridge=self.ridge, method=self.method, bias_correction=self.bias_correction)

    def _rows(self, cav_ids: Sequence[str], cand_ids: Sequence[str], *, create: bool) -> np.ndarray:
        """Row of each pair (P,) int64; −1 for unknown pairs unless ``create``."""
        if len(cav_ids) != len(cand_ids):
            raise ValueError(f"{len(cav_ids)} CAV ids but {len(cand_ids)} candidate ids")
        cav_list, cand_list = list(cav_ids), list(cand_ids)
        last = self._last_lookup
        if last is not None and last[0] == self._layout and last[1] == cav_list and last[2] == cand_list:
            return last[3].copy()
        get = self._row_of.get
        rows = np.fromiter(map(get, zip(cav_list, cand_list), repeat(-1)), dtype=np.int64, count=len(cav_list))
        missing = np.flatnonzero(rows < 0)
        if create and missing.size:
            for i in missing.tolist():
                key = (cav_list[i], cand_list[i])
                row = get(key, -1)
                rows[i] = row if row >= 0 else self._allocate(key)
            self._active[rows[missing]] = True
        if create or not missing.size:
            self._last_lookup = (self._layout, cav_list, cand_list, rows.copy())
        return rows

    def _allocate(self, key: PairKey) -> int:
        if not self._free:
            self._grow(2 * self._capacity)
        row = self._free.pop()
        self._row_of[key] = row
        self._layout += 1
        self._key_of[row] = key
        self._rows_of_cav.setdefault(key[0], set()).add(row)
        self._rows_of_cand.setdefault(key[1], set()).add(row)
        return row

    def _release(self, rows: Sequence[int]) -> None:
        """Drop the pairs held in ``rows`` and make the rows free (their stale data stays masked)."""
        rows = [row for row in rows if self._key_of[row] is not None]
        if not rows:
            return
        for row in rows:
            key = self._key_of[row]
            del self._row_of[key]
            for index, name in ((self._rows_of_cav, key[0]), (self._rows_of_cand, key[1])):
                members = index[name]
                members.discard(row)
                if not members:
                    del index[name]
            self._key_of[row] = None
        self._layout += 1
        self._active[rows] = False
        self._count[rows] = 0
        self._pending_call[rows] = _NO_CALL
        self._cached_version[rows] = -1
        self._free.extend(rows)

    def _grow(self, capacity: int) -> None:
        """Reallocate every per-row array with ``capacity`` rows (new rows free, zero-filled)."""
        old = self._capacity
        width = self._feature_dim + self.target_dim

        def resized(name: str, shape: tuple[int, ...], dtype: type, fill: float) -> np.ndarray:
            # zeros come from calloc (pages zeroed lazily by the OS): growing a large ring buffer costs ~nothing
            arr = np.zeros((capacity, *shape), dtype) if fill == 0 else np.full((capacity, *shape), fill, dtype)
            if old:
                arr[:old] = getattr(self, name)
            return arr

        self._data = resized("_data", (self._stride, width + 1), np.float64, 0.0)
        self._reference = resized("_reference", (width + 1,), np.float64, 0.0)
        self._pending = resized("_pending", (self._feature_dim,), np.float64, 0.0)
        self._pending_call = resized("_pending_call", (), np.int64, _NO_CALL)
        self._count = resized("_count", (), np.int64, 0)
        self._cached_version = resized("_cached_version", (), np.int64, -1)
        self._cached_bits = resized("_cached_bits", (), np.float64, np.nan)
        self._cached_stderr = resized("_cached_stderr", (), np.float64, np.nan)
        self._active = resized("_active", (), bool, False)
        self._key_of.extend([None] * (capacity - old))
        self._free.extend(range(capacity - 1, old - 1, -1))
        self._capacity = capacity

    @staticmethod
    def _check_shape(name: str, arr: np.ndarray, shape: tuple[int, int]) -> None:
        if arr.shape != shape:
            raise ValueError(f"observe: {name} must have shape {shape}, got {arr.shape}")
