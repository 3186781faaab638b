"""Rolling sample windows per (CAV, candidate) pair and their VoI scores (MODEL 8).

A :class:`VoITracker` serves one prediction target y observed ``horizon_slots`` calls after the features it is
paired with (MODEL 8: H_voi = 1 s ahead, i.e. 10 long-term slots of 0.1 s). Each call of :meth:`VoITracker.observe`
passes, for many pairs at once, the CAV's own state x_v, the candidate's state x_c and the target observed *now*;
the target completes the sample of the features the same pair had H calls ago,

    sample(t) = (x_v(t − H), x_c(t − H), y(t)),

and the features of this call wait in a ring of H slots. A pair observed at t but not at t − H gets no sample at t.
The sample chain of a pair starts when the pair is created (its first observation) and ends when it is dropped
(its CAV or candidate left, or it was not observed for ``evict_after`` calls); a pair created again starts a new
chain. Each pair keeps its F most recent samples in a ring buffer (rows of dropped pairs are recycled). Pairs are
keyed by the run's stable vehicle indices (``PairIndex`` keys ``cav << 32 | candidate``).

:meth:`VoITracker.scores` estimates the VoI of pairs with at least ``min_samples`` samples
(``estimator.plugin_voi``) and caches it until the pair gains samples; pairs with fewer get NaN, for the policy's
fallback rule.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from isac_cosim.errors import ConfigError
from isac_cosim.growable import Column, GrowableColumns, PairIndex
from isac_cosim.voi.estimator import METHODS, plugin_voi, window_scatter

if TYPE_CHECKING:
    from isac_cosim.config import VoIConfig


class VoITracker:
    """Sample windows and cached VoI(c → v) estimates of many (CAV, candidate) pairs (module docstring).

    Parameters
    ----------
    own_dim, cand_dim, target_dim : d_x (may be 0), d_c, d_y of the samples.
    floor : φ (d_y,), the targets' resolution (Φ = diag(φ²) of the estimator).
    window : F, samples kept per pair.
    horizon_slots : H, calls between the features and the target they are paired with (≥ 1).
    method : 'mi' or 'ratio'.
    min_samples : pairs with fewer samples get NaN scores (raised to 1 + d_x + d_c + 2, the fewest the estimator
        can use).
    evict_after : a pair not observed for this many calls is dropped.
    capacity : initial number of pair rows (grows by doubling).
    """

    def __init__(self, own_dim: int, cand_dim: int, target_dim: int, *, floor: np.ndarray, window: int = 200,
                 horizon_slots: int = 10, method: str = "mi", min_samples: int = 16, evict_after: int = 30,
                 capacity: int = 1024) -> None:
        if own_dim < 0 or cand_dim < 1 or target_dim < 1:
            raise ValueError(f"need own_dim ≥ 0, cand_dim ≥ 1, target_dim ≥ 1; got {own_dim}, {cand_dim}, "
                             f"{target_dim}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        if horizon_slots < 1 or evict_after < 1 or window < 2:
            raise ValueError(f"need horizon_slots ≥ 1, evict_after ≥ 1, window ≥ 2; got {horizon_slots}, "
                             f"{evict_after}, {window}")
        self.own_dim, self.cand_dim, self.target_dim = own_dim, cand_dim, target_dim
        self.floor = np.asarray(floor, dtype=np.float64)
        if self.floor.shape != (target_dim,) or not (self.floor > 0).all():
            raise ValueError(f"floor must hold {target_dim} positive resolutions, got {floor!r}")
        self.window, self.horizon, self.method = int(window), int(horizon_slots), method
        self.evict_after = int(evict_after)
        self.min_samples_effective = max(int(min_samples), own_dim + cand_dim + 3)
        self._features = own_dim + cand_dim
        width = self._features + target_dim
        self.pairs = PairIndex()
        self.rows = GrowableColumns({
            "data": Column((self.window, width), fill=np.nan),
            "count": Column(dtype=np.int64, fill=0),
            "pending": Column((self.horizon, self._features), fill=np.nan),
            "pending_call": Column((self.horizon,), dtype=np.int64, fill=-1),
            "last_call": Column(dtype=np.int64, fill=-1),
            "cached_count": Column(dtype=np.int64, fill=-1),
            "bits": Column(fill=np.nan), "stderr": Column(fill=np.nan)}, capacity)
        self.calls = 0

    @classmethod
    def from_config(cls, config: VoIConfig, own_dim: int, cand_dim: int, target_dim: int, floor: np.ndarray,
                    horizon_slots: int, **overrides: Any) -> VoITracker:
        """A tracker with ``window``, ``estimator`` and ``min_samples`` of ``config``."""
        kwargs: dict[str, Any] = dict(window=config.window, method=config.estimator,
                                      min_samples=config.min_samples, horizon_slots=horizon_slots,
                                      evict_after=max(horizon_slots + 1, overrides.pop("evict_after", 30)))
        kwargs.update(overrides)
        try:
            return cls(own_dim, cand_dim, target_dim, floor=floor, **kwargs)
        except ValueError as exc:
            raise ConfigError(f"voi: {exc}") from None

    # ------------------------------------------------------------------------------------------ updates
    def observe(self, keys: np.ndarray, own: np.ndarray | None, cand: np.ndarray, target_now: np.ndarray) -> None:
        """One call for P distinct pairs ``keys`` (P,) int64: own (P, d_x) or None, cand (P, d_c), target_now (P, d_y)
        (module docstring). Samples with a non-finite entry are not stored."""
        keys = np.asarray(keys, np.int64)
        n = keys.size
        own = np.zeros((n, 0)) if own is None else np.asarray(own, dtype=np.float64)
        cand = np.asarray(cand, dtype=np.float64)
        target_now = np.asarray(target_now, dtype=np.float64)
        for name, arr, dim in (("own", own, self.own_dim), ("cand", cand, self.cand_dim),
                               ("target_now", target_now, self.target_dim)):
            if arr.shape != (n, dim):
                raise ValueError(f"observe: {name} must have shape {(n, dim)}, got {arr.shape}")
        call = self.calls
        t = self.rows
        if n:
            rows, used = self.pairs.ensure(keys)
            t.ensure(used - 1)
            if np.bincount(rows).max() > 1:
                raise ValueError("observe: the same (CAV, candidate) pair appears twice in one call")
            _observe_kernel(rows, own, cand, target_now, call, call % self.horizon, self.horizon, self.window,
                            t.pending, t.pending_call, t.data, t.count, t.last_call)
        self.calls = call + 1
        if self.pairs.rows.size:
            stale = t.last_call[self.pairs.rows] < self.calls - self.evict_after
            if stale.any():
                t.reset(self.pairs.drop(stale))

    def forget_vehicles(self, index: np.ndarray) -> None:
        """Drop every pair whose CAV or candidate is one of these vehicles (they left the network)."""
        self.rows.reset(self.pairs.drop_vehicles(np.asarray(index, np.int64)))

    # ------------------------------------------------------------------------------------------ queries
    def scores(self, keys: np.ndarray, *, refresh: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """VoI(c → v) of P pairs on their windows: (bits (P,), stderr (P,), n_samples (P,)).

        bits and stderr are NaN for unknown pairs and pairs with fewer than ``min_samples_effective`` samples. With
        ``refresh=False`` nothing is re-estimated: each pair gets its last estimate (NaN if it never had one), so a
        caller can add samples every slot and re-estimate less often."""
        rows = self.pairs.find(np.asarray(keys, np.int64))
        t = self.rows
        known = rows >= 0
        safe = np.where(known, rows, 0)
        t.ensure(safe)
        n_samples = np.where(known, np.minimum(t.count[safe], self.window), 0)
        ready = known & (n_samples >= self.min_samples_effective)
        if refresh:
            todo = np.unique(rows[ready & (t.count[safe] != t.cached_count[safe])])
            if todo.size:
                n, scatter = window_scatter(t.data, rows=todo)
                bits, stderr, _ = plugin_voi(n, scatter, self.own_dim, self.cand_dim, self.floor, self.method)
                t.bits[todo], t.stderr[todo], t.cached_count[todo] = bits, stderr, t.count[todo]
        else:
            ready = known & (t.cached_count[safe] >= 0)
        return np.where(ready, t.bits[safe], np.nan), np.where(ready, t.stderr[safe], np.nan), n_samples

    def window_samples(self, key: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stored window of one pair, oldest first: own (n, d_x), cand (n, d_c), target (n, d_y)."""
        row = int(self.pairs.find(np.array([key], np.int64))[0])
        if row < 0:
            empty = np.zeros((0, self._features + self.target_dim))
        else:
            count = int(self.rows.count[row])
            n = min(count, self.window)
            empty = self.rows.data[row, (count - n + np.arange(n)) % self.window]
        return (empty[:, :self.own_dim], empty[:, self.own_dim:self._features], empty[:, self._features:])

    def __len__(self) -> int:
        return int(self.pairs.keys.size)


@numba.njit(cache=True)
def _observe_kernel(rows: np.ndarray, own: np.ndarray, cand: np.ndarray, target_now: np.ndarray, call: int,
                    slot: int, horizon: int, window: int, pending: np.ndarray, pending_call: np.ndarray,
                    data: np.ndarray, count: np.ndarray, last_call: np.ndarray) -> None:
    """One :meth:`VoITracker.observe` on the pair rows ``rows`` (P,) (distinct): the features pending in ``slot``
    since call − H and ``target_now`` (P, d_y) complete a sample (stored in the row's ring ``data`` (R, F, D) where
    all its entries are finite), then the features [own | cand] (P, d_x + d_c) of this call wait in ``slot``."""
    d_x, d_c = own.shape[1], cand.shape[1]
    d_f = d_x + d_c
    for i in range(rows.size):
        r = rows[i]
        if pending_call[r, slot] == call - horizon:
            finite = True
            for j in range(d_f):
                finite &= np.isfinite(pending[r, slot, j])
            for j in range(target_now.shape[1]):
                finite &= np.isfinite(target_now[i, j])
            if finite:
                at = count[r] % window
                for j in range(d_f):
                    data[r, at, j] = pending[r, slot, j]
                for j in range(target_now.shape[1]):
                    data[r, at, d_f + j] = target_now[i, j]
                count[r] += 1
        for j in range(d_x):
            pending[r, slot, j] = own[i, j]
        for j in range(d_c):
            pending[r, slot, d_x + j] = cand[i, j]
        pending_call[r, slot] = call
        last_call[r] = call
