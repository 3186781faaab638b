"""Relative change of one policy against another on the same sweep points (the paper's "X % better than" claims).

Rows are paired on (study, every axis value, seed): both policies ran the same configuration with the same seed
(common random numbers), so the paired difference Δ = proposed − benchmark removes the traffic variability shared by
both. Over the n pairs,

    relative change = mean(Δ) / mean(benchmark),
    95 % CI         = [mean(Δ) ∓ t₀.₉₇₅(n−1) · sd(Δ)/√n] / |mean(benchmark)|,

which treats mean(benchmark) as known (its own uncertainty is ignored: the interval is a little narrow when the
benchmark's mean is itself noisy). The same ratio per axis value ("cell") gives the range over the axis, the
counterpart of "up to X %" claims.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from isac_cosim.experiments.stats import t975


@dataclass(frozen=True)
class RelativeChange:
    """Relative change (a fraction: +0.2 = 20 % larger) of ``metric`` for the proposed policy against a benchmark."""

    metric: str
    n: int
    mean: float
    ci_low: float
    ci_high: float
    cells: dict[Any, float] = field(default_factory=dict)
    """Relative change per cell (tuple of axis values), same formula within the cell."""

    @property
    def cell_min(self) -> float:
        return min(self.cells.values()) if self.cells else math.nan

    @property
    def cell_max(self) -> float:
        return max(self.cells.values()) if self.cells else math.nan


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def relative_change(rows: Sequence[dict], proposed: str, benchmark: str, metric: str, cell_columns: Sequence[str],
                    where: dict[str, Any] | None = None, dedupe: bool = True) -> RelativeChange:
    """Paired relative change of ``metric`` (see the module docstring) over the rows with status ok that match
    ``where`` ({column: value}); pairs are keyed on ``cell_columns`` + seed. With ``dedupe`` a point that belongs
    to two studies (same point_id) is counted once."""

    def matches(r: dict) -> bool:
        if r.get("status") != "ok":
            return False
        for k, v in (where or {}).items():
            rv = r.get(k)
            if not (rv == v or (_finite(rv) and _finite(v) and math.isclose(rv, v))):
                return False
        return True

    def key(r: dict) -> tuple:
        return tuple(r.get(c) for c in cell_columns) + (r.get("seed"),)

    ours = {key(r): r for r in rows if r.get("policy") == proposed and matches(r)}
    theirs = {key(r): r for r in rows if r.get("policy") == benchmark and matches(r)}
    seen: set = set()
    pairs: list[tuple[tuple, float, float]] = []
    for k, r in ours.items():
        b = theirs.get(k)
        if b is None or not (_finite(r.get(metric)) and _finite(b.get(metric))):
            continue
        if dedupe:
            pid = r.get("point_id")
            if pid is not None and pid in seen:
                continue
            seen.add(pid)
        pairs.append((k[:-1], float(r[metric]), float(b[metric])))
    n = len(pairs)
    if n == 0:
        return RelativeChange(metric, 0, math.nan, math.nan, math.nan)
    d = np.array([p - b for _, p, b in pairs])
    base = float(np.mean([b for _, _, b in pairs]))
    cells: dict[Any, float] = {}
    for cell in dict.fromkeys(c for c, _, _ in pairs):
        cd = [(p - b, b) for c, p, b in pairs if c == cell]
        cb = float(np.mean([b for _, b in cd]))
        cells[cell] = float(np.mean([x for x, _ in cd])) / cb if cb != 0 else math.nan
    if base == 0:
        return RelativeChange(metric, n, math.nan, math.nan, math.nan, cells)
    mean = float(d.mean()) / base
    half = t975(n - 1) * float(d.std(ddof=1)) / math.sqrt(n) / abs(base) if n > 1 else math.nan
    return RelativeChange(metric, n, mean, mean - half, mean + half, cells)


def verdict(change: RelativeChange, claimed_sign: int) -> str:
    """'as claimed' when the CI lies on the claimed side of zero (+1: an increase, −1: a decrease), 'opposite'
    when it lies on the other side, 'not significant' when it contains zero, 'no data' without pairs."""
    if change.n == 0 or not math.isfinite(change.mean):
        return "no data"
    if not (math.isfinite(change.ci_low) and math.isfinite(change.ci_high)):
        return "not significant"
    if change.ci_low > 0:
        return "as claimed" if claimed_sign > 0 else "opposite"
    if change.ci_high < 0:
        return "as claimed" if claimed_sign < 0 else "opposite"
    return "not significant"
