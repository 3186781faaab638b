"""Serving clusters, OFDMA resource units and schedulers (MODEL 5, 6).

* Serving cluster 𝓡_v: the RSUs with the largest large-scale gain, i.e. the nearest, nearest first.
* RU assignment ρ_vᵏ ∈ {0, 1}. OFDMA rule: an RSU carries at most one stream per RU; a vehicle with ρ_vᵏ = 1 is
  served on RU k by every RSU of its cluster. HDVs may be given RUs: a sensing-only beam.
* The one exception (MODEL 12 dou_lite): a declared NOMA pair (:class:`NomaPairs`, built by ``radio/noma.py``) shares
  one beam, so its two vehicles may sit on the same RSU and RU, provided they have the same cluster and exactly
  the same RUs. Everything else still obeys the rule.

Schedulers are objects chosen by name (:func:`make_scheduler`) that turn per-vehicle RU demand into an
:class:`Allocation`. They work on *cluster groups*: vehicles with the same RSU set compete for the same
resource, so the RUs are first shared out between the few groups (max–min fair water-filling under the per-RSU
capacity K, then first-fit RU sets), and then, inside every group at once, handed to vehicles in priority order.
No per-vehicle Python loop; the loops run over groups (≤ R·(R−1)/2 + R).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple, Protocol

import numpy as np

from isac_cosim.errors import UserError


class OfdmaError(UserError):
    """An allocation breaks the OFDMA rule or references RSUs that do not exist (MODEL 5)."""


@dataclass(frozen=True)
class Allocation:
    """Serving clusters and RU assignment of one short-term slot (MODEL 5).

    clusters: (V, C) int64, RSU indices of each vehicle's serving cluster, nearest first; −1 pads shorter
              clusters (a vehicle with no RSU gets no RU).
    rho:      (V, K) bool, ρ_vᵏ: vehicle v is served (or, if an HDV, illuminated) on RU k by its whole cluster.

    Treat it as immutable: its active entries are derived once (:attr:`entries`) and cached.
    """

    clusters: np.ndarray
    rho: np.ndarray

    def __post_init__(self) -> None:
        clusters = np.asarray(self.clusters, dtype=np.int64)
        rho = np.asarray(self.rho, dtype=bool)
        if clusters.ndim != 2 or rho.ndim != 2 or clusters.shape[0] != rho.shape[0]:
            raise OfdmaError(f"clusters (V, C) and rho (V, K) disagree: {clusters.shape} vs {rho.shape}")
        object.__setattr__(self, "clusters", clusters)
        object.__setattr__(self, "rho", rho)

    @classmethod
    def from_entries(cls, clusters: np.ndarray, veh: np.ndarray, ru: np.ndarray, n_ru: int) -> Allocation:
        """Build from the active (vehicle, RU) entries (each (A,) int64, no repeats) without scanning ρ."""
        n_veh = clusters.shape[0]
        rho = np.zeros((n_veh, n_ru), dtype=bool)
        if len(veh) == 0:
            alloc = cls(clusters, rho)
            alloc.__dict__["entries"] = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
            return alloc
        rho[veh, ru] = True
        alloc = cls(clusters, rho)
        key = np.asarray(ru, dtype=np.int64) * n_veh + np.asarray(veh, dtype=np.int64)
        key.sort()
        alloc.__dict__["entries"] = tuple(np.divmod(key, n_veh))
        return alloc

    @cached_property
    def entries(self) -> tuple[np.ndarray, np.ndarray]:
        """(ru, veh), each (A,) int64: the ρ = 1 entries in RU-major order (cached)."""
        flat = np.flatnonzero(self.rho.T.ravel())
        n_veh = self.rho.shape[0]
        return flat // n_veh, flat % n_veh


@dataclass(frozen=True)
class NomaPairs:
    """Declared NOMA pairs of one short-term slot (MODEL 12 dou_lite step 1); indices are vehicle rows of the
    slot's SlotGeometry / Allocation.

    near:      (Q,) int64, the near user of each pair (larger large-scale gain; decodes with SIC)
    far:       (Q,) int64, the far user of each pair
    far_share: (Q,) float64 in [½, 1], a_f: the far user's share of the pair beam's power

    The 2Q vehicles are distinct (pairs are disjoint). Arrays are converted to int64 / float64.
    """

    near: np.ndarray
    far: np.ndarray
    far_share: np.ndarray

    def __post_init__(self) -> None:
        near = np.asarray(self.near, dtype=np.int64)
        far = np.asarray(self.far, dtype=np.int64)
        share = np.asarray(self.far_share, dtype=np.float64)
        if near.ndim != 1 or far.shape != near.shape or share.shape != near.shape:
            raise ValueError(f"NomaPairs: near, far and far_share must be (Q,) arrays of one length, got "
                             f"{near.shape}, {far.shape}, {share.shape}")
        bad = ~(np.isfinite(share) & (share >= 0.5) & (share <= 1.0))
        if bad.any():
            q = int(np.flatnonzero(bad)[0])
            raise ValueError(f"NomaPairs: pair {q}: far_share {float(share[q])!r} outside [0.5, 1] (MODEL 12)")
        both = np.concatenate([near, far])
        if np.unique(both).size != both.size:
            values, counts = np.unique(both, return_counts=True)
            raise ValueError(f"NomaPairs: vehicle {int(values[counts > 1][0])} appears in more than one place "
                             "(pairs are disjoint and near ≠ far)")
        object.__setattr__(self, "near", near)
        object.__setattr__(self, "far", far)
        object.__setattr__(self, "far_share", share)

    @property
    def n_pairs(self) -> int:
        """Q, the number of (near, far) pairs."""
        return int(self.near.size)

    def check(self, n_vehicles: int) -> None:
        """Raise OfdmaError if a pair names a vehicle outside 0..V−1."""
        both = np.concatenate([self.near, self.far])
        if both.size and (both.min() < 0 or both.max() >= n_vehicles):
            q = int(np.flatnonzero((both < 0) | (both >= n_vehicles))[0]) % self.near.size
            raise OfdmaError(f"NOMA pair {q} (near {self.near[q]}, far {self.far[q]}): vehicle index outside "
                             f"0..{n_vehicles - 1}")

    def partner(self, n_vehicles: int) -> np.ndarray:
        """(V,) int64: the other vehicle of each paired vehicle's pair, −1 for unpaired vehicles."""
        out = np.full(n_vehicles, -1, dtype=np.int64)
        out[self.near] = self.far
        out[self.far] = self.near
        return out


class StreamTable(NamedTuple):
    """The streams of a slot in OFDMA order, derived from an :class:`Allocation` (MODEL 5).

    Entries are the A active (vehicle, RU) pairs, RU-major: entry a is vehicle ``veh[a]`` on RU ``ru[a]``, and
    ``slot[a]`` is its index among the ≤ J vehicles active on that RU (the victims of that RU).

    ru, veh, slot:  (A,) int64
    n_slots:        J = the most vehicles active on one RU (≤ R; ≤ 2R with NOMA pairs)
    server:         (K, R) int64, the vehicle RSU r serves on RU k, −1 where r is idle on k; for a NOMA pair the
                    far user, whose beam carries both (MODEL 12)
    server_slot:    (K, R) int64, the slot of that vehicle on RU k, −1 where idle
    entry_server:   (A, R) int64, server[ru[a]]: whom each RSU serves on the entry's RU
    entry_owner:    (A, R) int64, server_slot[ru[a]]
    stream_entry:   (S,) int64, the entry a of every stream (RSU r beams on RU ru[a] toward veh[a]; a NOMA
                    pair has one beam but two streams, one per vehicle, both sensed)
    stream_rsu:     (S,) int64, the RSU of every stream
    stream_cell:    (S,) int64, stream_entry·R + stream_rsu, the stream's cell in (A, R) arrays
    """

    ru: np.ndarray
    veh: np.ndarray
    slot: np.ndarray
    n_slots: int
    server: np.ndarray
    server_slot: np.ndarray
    entry_server: np.ndarray
    entry_owner: np.ndarray
    stream_entry: np.ndarray
    stream_rsu: np.ndarray
    stream_cell: np.ndarray


def serving_clusters(rsu_pos_m: np.ndarray, veh_pos_m: np.ndarray, cluster_size: int) -> np.ndarray:
    """The ``cluster_size`` nearest RSUs of each vehicle, nearest first (MODEL 5); (V, C) int64.

    rsu_pos_m: (R, 3); veh_pos_m: (V, 3). Free-space large-scale gain falls with the 3-D distance, so the largest
    gain is the nearest RSU. Ties go to the lower RSU index.
    """
    diff = veh_pos_m[:, None, :] - rsu_pos_m[None, :, :]
    d2 = np.einsum("vri,vri->vr", diff, diff)
    c = min(cluster_size, rsu_pos_m.shape[0])
    return np.argsort(d2, axis=1, kind="stable")[:, :c].astype(np.int64)


def stream_table(alloc: Allocation, n_rsus: int, noma: NomaPairs | None = None) -> StreamTable:
    """Derive the stream structure of ``alloc`` and enforce the OFDMA rule (MODEL 5).

    With ``noma``, exactly the declared pairs may share an RSU and RU (MODEL 12); their near users ride on the far
    users' beams (``server`` names the far user).

    Raises OfdmaError naming the RSU, the RU and the vehicles in conflict, an out-of-range or repeated RSU in a
    cluster, a vehicle that has RUs but no RSU, or a NOMA pair whose vehicles differ in cluster or RUs.
    """
    clusters = alloc.clusters
    n_ru = alloc.rho.shape[1]
    n_col = clusters.shape[1]
    lowest, highest = clusters.min(initial=0), clusters.max(initial=-1)
    if lowest < -1 or highest >= n_rsus:
        v = int(np.flatnonzero(((clusters < -1) | (clusters >= n_rsus)).any(axis=1))[0])
        raise OfdmaError(f"vehicle {v}: cluster {clusters[v].tolist()} names an RSU outside 0..{n_rsus - 1}")
    if n_col > 1:
        if n_col == 2:
            dup = (clusters[:, 0] == clusters[:, 1]) & (clusters[:, 0] >= 0)
        else:
            srt = np.sort(clusters, axis=1)
            dup = ((srt[:, 1:] == srt[:, :-1]) & (srt[:, 1:] >= 0)).any(axis=1)
        if dup.any():
            v = int(np.flatnonzero(dup)[0])
            raise OfdmaError(f"vehicle {v}: cluster {clusters[v].tolist()} repeats an RSU")
    ru, veh = alloc.entries
    n_entries = ru.size
    rsu = clusters.take(veh, axis=0).ravel()
    entry = np.arange(n_entries).repeat(n_col)
    if lowest < 0:
        ok = rsu >= 0
        orphan = ~ok.reshape(n_entries, n_col).any(axis=1)
        if orphan.any():
            raise OfdmaError(f"vehicle {int(veh[orphan][0])} has RUs but an empty serving cluster")
        entry, rsu = entry[ok], rsu[ok]
    counts = np.bincount(ru, minlength=n_ru)
    n_slots = int(counts.max(initial=0))
    slot = np.arange(n_entries) - (counts.cumsum() - counts).take(ru)
    cell = ru.take(entry) * n_rsus + rsu
    lead_cell, lead_entry, hint = cell, entry, ""
    if noma is not None:
        lead = ~check_pairs(alloc, noma).take(veh.take(entry))
        lead_cell, lead_entry, hint = cell[lead], entry[lead], "; only declared NOMA pairs may share"
    load = np.bincount(lead_cell, minlength=n_ru * n_rsus)
    if load.max(initial=0) > 1:
        k, r = divmod(int(np.argmax(load)), n_rsus)
        clash = np.unique(veh[lead_entry[lead_cell == k * n_rsus + r]])
        raise OfdmaError(f"OFDMA rule broken: RSU {r} would carry vehicles {clash[0]} and {clash[1]} on RU {k} "
                         f"(an RSU carries at most one stream per RU{hint})")
    server = np.full((n_ru, n_rsus), -1, dtype=np.int64)
    server_slot = np.full((n_ru, n_rsus), -1, dtype=np.int64)
    server.ravel()[lead_cell] = veh.take(lead_entry)
    server_slot.ravel()[lead_cell] = slot.take(lead_entry)
    return StreamTable(ru=ru, veh=veh, slot=slot, n_slots=n_slots, server=server, server_slot=server_slot,
                       entry_server=server.take(ru, axis=0), entry_owner=server_slot.take(ru, axis=0),
                       stream_entry=entry, stream_rsu=rsu, stream_cell=entry * n_rsus + rsu)


def validate_allocation(alloc: Allocation, n_rsus: int, n_ru: int | None = None, noma: NomaPairs | None = None
                        ) -> None:
    """Raise OfdmaError unless ``alloc`` obeys the OFDMA rule with R RSUs (and K RUs, if given) (MODEL 5), the
    declared NOMA pairs ``noma`` excepted (MODEL 12)."""
    if n_ru is not None and alloc.rho.shape[1] != n_ru:
        raise OfdmaError(f"rho has {alloc.rho.shape[1]} RUs per vehicle, expected K = {n_ru}")
    stream_table(alloc, n_rsus, noma)


def check_pairs(alloc: Allocation, noma: NomaPairs) -> np.ndarray:
    """Check that every NOMA pair has one cluster (as a set) and exactly the same RUs (MODEL 12).

    Returns the riders, (V,) bool: True for the near users, whose data ride on their far partner's beam.
    Raises OfdmaError naming the pair and its vehicles otherwise (or for vehicle indices outside 0..V−1).
    """
    n_veh = alloc.rho.shape[0]
    noma.check(n_veh)
    near, far = noma.near, noma.far
    bad_cluster = (np.sort(alloc.clusters[near], axis=1) != np.sort(alloc.clusters[far], axis=1)).any(axis=1)
    if bad_cluster.any():
        q = int(np.flatnonzero(bad_cluster)[0])
        raise OfdmaError(f"NOMA pair {q} (near {near[q]}, far {far[q]}): serving clusters "
                         f"{alloc.clusters[near[q]].tolist()} and {alloc.clusters[far[q]].tolist()} differ "
                         "(a pair is served by one cluster, MODEL 12)")
    differ = alloc.rho[near] != alloc.rho[far]
    if differ.any():
        q, k = (int(x) for x in np.argwhere(differ)[0])
        raise OfdmaError(f"NOMA pair {q} (near {near[q]}, far {far[q]}): RU {k} is given to only one of them "
                         "(a pair shares all of its RUs, MODEL 12; see pair_allocation)")
    rider = np.zeros(n_veh, dtype=bool)
    rider[near] = True
    return rider


# --------------------------------------------------------------------------------------------- schedulers
class Scheduler(Protocol):
    """Turns per-vehicle RU demand into an OFDMA-compliant :class:`Allocation` (MODEL 5)."""

    name: str

    def schedule(self, demand_ru: np.ndarray, clusters: np.ndarray, n_rsus: int, n_ru: int,
                 weight: np.ndarray | None = None, veh_keys: np.ndarray | None = None) -> Allocation:
        """demand_ru (V,) int RUs wanted (0 = none); clusters (V, C); weight (V,) ≥ 0; veh_keys (V,) unique ids."""
        ...


def _pick(free: int, n: int, pattern: str) -> int:
    """n of the free RUs (bit mask ``free``, bit k = RU k) as a bit mask: the lowest (contiguous) or evenly spread
    over the free ones in ascending order (comb: the ⌊(i + ½)·n_free/n⌋-th free RU, i < n)."""
    size = free.bit_count()
    if n >= size:
        return free
    if n <= 0:
        return 0
    if pattern == "comb":
        spare = [k for k in range(free.bit_length()) if free >> k & 1]
        taken = 0
        for i in range(n):
            taken |= 1 << spare[int((i + 0.5) * size / n)]
        return taken
    lo, hi = n, free.bit_length()
    while lo < hi:
        mid = (lo + hi) // 2
        if (free & ((1 << mid) - 1)).bit_count() >= n:
            hi = mid
        else:
            lo = mid + 1
    return free & ((1 << lo) - 1)


def _mask_rus(masks: list[int], n_ru: int) -> tuple[np.ndarray, np.ndarray]:
    """The RUs of bit masks (G,) over K RUs: (sizes (G,) int64, RUs (Σ sizes,) int64, ascending per mask)."""
    n_bytes = (n_ru + 7) // 8
    raw = np.frombuffer(b"".join(m.to_bytes(n_bytes, "little") for m in masks), dtype=np.uint8)
    bits = np.unpackbits(raw, bitorder="little").reshape(len(masks), 8 * n_bytes)
    row, ru = bits.nonzero()
    return np.bincount(row, minlength=len(masks)), ru.astype(np.int64)


def water_fill(demand: Sequence[float], share: Sequence[float], groups: Sequence[Sequence[int]], n_rsus: int,
               capacity: int) -> list[int]:
    """Max–min fair RU quotas of cluster groups under a per-RSU capacity (progressive filling).

    demand[g]: RUs group g wants; share[g] > 0: the rate at which its allocation grows (its weight); groups[g]:
    its RSUs. Every unfrozen group grows at its rate until its demand is met or one of its RSUs is full.
    Returns integer quotas with Σ_{g∋r} quota_g ≤ capacity for every RSU r. Pure Python: G and R are small.
    """
    n = len(demand)
    alloc = [0.0] * n
    used = [0.0] * n_rsus
    act = [g for g in range(n) if not (demand[g] <= 0 or share[g] <= 0)]
    full = capacity - 1e-9
    while act:
        rate = [0.0] * n_rsus
        for g in act:
            for r in groups[g]:
                rate[r] += share[g]
        t = min([(demand[g] - alloc[g]) / share[g] for g in act])
        t = min([t] + [(capacity - used[r]) / rate[r] for r in range(n_rsus) if rate[r] > 0])
        t = max(t, 0.0)
        for g in act:
            alloc[g] += share[g] * t
        for r in range(n_rsus):
            used[r] += rate[r] * t
        act = [g for g in act if not (alloc[g] >= demand[g] - 1e-9 or any([used[r] >= full for r in groups[g]]))]
    return [int(math.floor(x + 1e-9)) for x in alloc]


_RANK_BITS = 20

_LOOKUP_RSUS = 12
"""Up to this many RSUs, cluster groups are found through a table of the 2^R RSU sets (else ``np.unique``)."""


def _any_column(mask: np.ndarray) -> np.ndarray:
    """``mask.any(axis=1)`` for a (V, C) bool array with few columns, by C − 1 element-wise ORs (cheaper)."""
    if mask.shape[1] == 0:
        return np.zeros(mask.shape[0], dtype=bool)
    out = mask[:, 0]
    for c in range(1, mask.shape[1]):
        out = out | mask[:, c]
    return out


@functools.lru_cache(maxsize=8)
def _rsu_bits(n_rsus: int) -> np.ndarray:
    """(R + 1,) int64 read-only: 0 for "no RSU" (index 0, cluster −1), then 2^r for RSU r (index r + 1)."""
    bit = np.zeros(n_rsus + 1, dtype=np.int64)
    bit[1:] = np.left_shift(np.int64(1), np.arange(n_rsus, dtype=np.int64))
    bit.flags.writeable = False
    return bit


def _cluster_groups(clusters: np.ndarray, n_rsus: int) -> tuple[np.ndarray, np.ndarray]:
    """The distinct RSU sets of (V, C) clusters (−1 padded) as ascending bit masks (G,) int64 and the group of
    every vehicle (V,) int64, i.e. ``np.unique(bits, return_inverse=True)`` of the masks Σ_c 2^cluster[v, c]."""
    cells = _rsu_bits(n_rsus).take(clusters + 1, mode="clip")  # out-of-range RSUs: stream_table rejects them later
    bits = cells[:, 0] if clusters.shape[1] else np.zeros(clusters.shape[0], dtype=np.int64)
    for c in range(1, clusters.shape[1]):
        bits = bits + cells[:, c]
    if n_rsus > _LOOKUP_RSUS:
        masks, group = np.unique(bits, return_inverse=True)
        return masks, group.reshape(-1)
    present = np.bincount(bits, minlength=1 << n_rsus)
    masks = present.nonzero()[0]
    lookup = np.zeros(present.size, dtype=np.int64)
    lookup[masks] = np.arange(masks.size)
    return masks, lookup.take(bits)


class _GroupScheduler:
    """Shared machinery: cluster groups, water-filled quotas, first-fit RU sets, in-group priority order."""

    name = ""

    def __init__(self, ru_pattern: str = "contiguous") -> None:
        if ru_pattern not in ("contiguous", "comb"):
            raise UserError(f"radio.ru_pattern: expected 'contiguous' or 'comb', got {ru_pattern!r}")
        self.ru_pattern = ru_pattern
        self.reset()

    def reset(self) -> None:
        """Forget the service history (a new episode)."""
        self._now = 0
        self._keys = np.zeros(0, dtype=np.int64)
        self._last = np.zeros(0, dtype=np.int64)

    def _last_served(self, keys: np.ndarray) -> np.ndarray:
        """Queue stamp of each vehicle: (2t + 1)·2²⁰ + its service rank if last served in slot t, 2t·2²⁰ if it
        first appeared in slot t.

        Ascending stamps are the round-robin queue: a served vehicle goes to the tail, in the order it was
        served; a newcomer joins the tail behind the vehicles served in earlier slots.
        """
        arrival = (2 * self._now) << _RANK_BITS
        if self._keys.size == 0:
            return np.full(keys.size, arrival, dtype=np.int64)
        idx = np.minimum(np.searchsorted(self._keys, keys), self._keys.size - 1)
        return np.where(self._keys[idx] == keys, self._last[idx], arrival)

    def _priority(self, last: np.ndarray, keys: np.ndarray, weight: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _share(self, demand: list[float], weighted: list[float]) -> list[float]:
        """Per-group growth rate of the water-filling from the groups' demand and Σ weight·demand."""
        raise NotImplementedError

    def schedule(self, demand_ru: np.ndarray, clusters: np.ndarray, n_rsus: int, n_ru: int,
                 weight: np.ndarray | None = None, veh_keys: np.ndarray | None = None) -> Allocation:
        """Allocate RUs for one short-term slot; see :class:`Scheduler`. Advances the scheduler's state."""
        clusters = np.asarray(clusters, dtype=np.int64)
        n_veh = clusters.shape[0]
        keys = np.arange(n_veh, dtype=np.int64) if veh_keys is None else np.asarray(veh_keys, dtype=np.int64)
        w = np.ones(n_veh) if weight is None else np.asarray(weight, dtype=np.float64)
        valid = clusters >= 0
        demand = np.minimum(np.asarray(demand_ru, dtype=np.int64), n_ru)
        demand = np.maximum(demand, 0) * _any_column(valid)
        last = self._last_served(keys)
        act = (demand > 0).nonzero()[0]
        veh = ru = act[:0]
        if act.size:
            rank = np.empty(n_veh, dtype=np.int64)
            rank[self._priority(last, keys, w)] = np.arange(n_veh)
            veh, ru = self._fill(act, demand, w, rank, clusters, valid, n_rsus, n_ru)
        new_last = last.copy()
        if act.size:
            new_last[veh] = ((2 * self._now + 1) << _RANK_BITS) + rank[veh]
        order = keys.argsort(kind="stable")
        self._keys, self._last = keys[order], new_last[order]
        self._now += 1
        return Allocation.from_entries(clusters, veh, ru, n_ru)

    def _fill(self, act: np.ndarray, demand: np.ndarray, w: np.ndarray, rank: np.ndarray, clusters: np.ndarray,
              valid: np.ndarray, n_rsus: int, n_ru: int) -> tuple[np.ndarray, np.ndarray]:
        """The (vehicle, RU) entries granted to the vehicles ``act`` with positive demand."""
        masks, group = _cluster_groups(clusters[act], n_rsus)
        n_groups = masks.size
        groups = [[r for r in range(n_rsus) if (mask >> r) & 1] for mask in masks.tolist()]
        dem = demand[act]
        g_demand = np.bincount(group, weights=dem, minlength=n_groups).tolist()
        g_share = self._share(g_demand, np.bincount(group, weights=dem * w[act], minlength=n_groups).tolist())
        quota = water_fill(g_demand, g_share, groups, n_rsus, n_ru)
        sizes, pool = _mask_rus(self._group_rus(quota, g_demand, groups, n_rsus, n_ru), n_ru)
        pool_start = sizes.cumsum() - sizes

        order = (group * rank.size + rank[act]).argsort(kind="stable")
        veh, g, n = act[order], group[order], dem[order]
        before = n.cumsum() - n
        before -= before[np.searchsorted(g, np.arange(n_groups))][g]
        units = np.minimum(np.maximum(sizes[g] - before, 0), n)
        total = int(units.sum())
        if total == 0:
            return veh[:0], veh[:0]
        tok = np.arange(veh.size).repeat(units)
        unit = np.arange(total) - (units.cumsum() - units).repeat(units)
        tg = g[tok]
        if self.ru_pattern == "comb":
            srt = np.lexsort((tok, unit, tg))
            counts = np.bincount(tg, minlength=n_groups)
            pos = np.empty(total, dtype=np.int64)
            pos[srt] = np.arange(total) - (counts.cumsum() - counts)[tg[srt]]
        else:
            pos = before[tok] + unit
        return veh[tok], pool[pool_start[tg] + pos]

    def _group_rus(self, quota: list[int], g_demand: list[float], groups: list[list[int]], n_rsus: int,
                   n_ru: int) -> list[int]:
        """First-fit RU sets of the groups: quotas first (largest first), then leftovers to unmet demand.

        Returns each group's RUs as a bit mask (bit k: RU k). The free RUs of each RSU are bit masks too: there
        are G ≤ R·(R−1)/2 + R groups and two passes, so integer operations beat small-array NumPy calls here.
        """
        free = [(1 << n_ru) - 1] * n_rsus
        order = sorted(range(len(quota)), key=lambda g: -quota[g])
        owned = [0] * len(quota)

        def grant(g: int, want: int) -> None:
            both = free[groups[g][0]]
            for r in groups[g][1:]:
                both &= free[r]
            taken = _pick(both, want, self.ru_pattern)
            for r in groups[g]:
                free[r] &= ~taken
            owned[g] |= taken

        for g in order:
            if quota[g] > 0:
                grant(g, quota[g])
        for g in order:
            have = owned[g].bit_count()
            if int(g_demand[g]) > have:
                grant(g, int(g_demand[g]) - have)
        return owned


class RoundRobinScheduler(_GroupScheduler):
    """Round robin: inside a group the vehicle served longest ago goes first; groups share by demand.

    Stateful: the history is keyed by ``veh_keys`` (pass stable ids, e.g. integer-coded SUMO ids, so that
    vehicles entering and leaving do not perturb the rotation; default: the row index).
    """

    name = "round_robin"

    def _priority(self, last: np.ndarray, keys: np.ndarray, weight: np.ndarray) -> np.ndarray:
        return np.lexsort((keys, last))

    def _share(self, demand: list[float], weighted: list[float]) -> list[float]:
        return demand


class RequestWeightedScheduler(_GroupScheduler):
    """Request-weighted: higher weight first (ties: served longest ago); groups share by Σ weight·demand."""

    name = "request_weighted"

    def _priority(self, last: np.ndarray, keys: np.ndarray, weight: np.ndarray) -> np.ndarray:
        return np.lexsort((keys, last, -weight))

    def _share(self, demand: list[float], weighted: list[float]) -> list[float]:
        return weighted


SCHEDULERS = {"round_robin": RoundRobinScheduler, "request_weighted": RequestWeightedScheduler}


def make_scheduler(name: str, ru_pattern: str = "contiguous") -> Scheduler:
    """A scheduler by its config name (``radio.scheduler``) with the RU pattern ``radio.ru_pattern``."""
    try:
        cls = SCHEDULERS[name]
    except KeyError:
        known = ", ".join(SCHEDULERS)
        raise UserError(f"radio.scheduler: unknown scheduler {name!r} (known: {known})") from None
    return cls(ru_pattern)
