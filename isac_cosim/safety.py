"""Safety metrics (MODEL 7.5): spacing and velocity errors, time to collision, risk, CR ratio and TET, rear risk,
cut-in conflicts and collision events.

Pure and batched: arrays in, arrays out. An *instance* is one (CAV, leader, short-term slot) triple; a CAV
without a leader contributes exposure time (for TET's vehicle-hours) but no instance.

* desired gap d = d_0 + T_v ϑ_v; spacing error e = Δq − d; velocity error ẽ = ϑ_v − ϑ_{v−1};
* TTC Ξ = Δq / (ϑ_v − ϑ_{v−1}) when closing (ϑ_v > ϑ_{v−1}), else +∞; a non-positive gap gives Ξ = 0;
* risk threshold Ξ_th = δ_react + ϑ_v / |z_min|; an instance is risky iff Ξ < Ξ_th;
* CR ratio = risky instances / all instances;
* TTC statistics over closing instances: mean (each TTC clipped to ``ttc_clip_s`` first, because an unclipped
  mean is dominated by nearly-parallel pairs with TTC of hours), median and 5th percentile (unclipped);
* TET = seconds spent in risky instances per vehicle-hour of CAV exposure;
* rear risk: the same test on (follower, CAV) pairs, with the follower's speed in Ξ_th (:func:`evaluate` on the
  follower's gap to the CAV), so that needless braking shows its cost to the traffic behind;
* cut-in conflict: a vehicle becomes a CAV's predecessor with Ξ < Ξ_th at that moment (:func:`cutin_conflicts`);
* collision events: SUMO reports an overlapping pair in every step it lasts; a pair counts once per event, i.e. when
  it collides in a step after a step in which it did not (:class:`CollisionEvents`), by type and by who is
  involved.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from isac_cosim.config import SafetyConfig

TTC_CLIP_S = 30.0
"""TTC values are clipped to this before averaging (the median and percentiles use the raw values)."""


def desired_gap_m(speed_mps: np.ndarray, cfg: SafetyConfig) -> np.ndarray:
    """d = d_0 + T_v ϑ_v (MODEL 7). Shape of ``speed_mps``."""
    return cfg.standstill_gap_m + cfg.time_headway_s * np.asarray(speed_mps, float)


def spacing_error_m(gap_m: np.ndarray, speed_mps: np.ndarray, cfg: SafetyConfig) -> np.ndarray:
    """e = Δq − (d_0 + T_v ϑ_v)."""
    return np.asarray(gap_m, float) - desired_gap_m(speed_mps, cfg)


def velocity_error_mps(speed_mps: np.ndarray, leader_speed_mps: np.ndarray) -> np.ndarray:
    """ẽ = ϑ_v − ϑ_{v−1}."""
    return np.asarray(speed_mps, float) - np.asarray(leader_speed_mps, float)


def time_to_collision_s(gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray) -> np.ndarray:
    """Ξ = Δq/(ϑ_v − ϑ_{v−1}) if closing, +∞ otherwise; 0 for a non-positive gap (MODEL 7, E17/E18)."""
    gap = np.asarray(gap_m, float)
    closing = np.asarray(speed_mps, float) - np.asarray(leader_speed_mps, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ttc = np.where(closing > 0, np.maximum(gap, 0.0) / closing, np.inf)
    return np.where(gap <= 0, 0.0, ttc)


def risk_threshold_s(speed_mps: np.ndarray, cfg: SafetyConfig) -> np.ndarray:
    """Ξ_th = δ_react + ϑ_v/|z_min| (MODEL 7, E19)."""
    return cfg.react_s + np.asarray(speed_mps, float) / cfg.brake_mps2


def extrapolate_gap_m(gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray,
                      elapsed_s: np.ndarray | float) -> np.ndarray:
    """Gap after ``elapsed_s`` under MODEL 1's constant-velocity extrapolation within a long-term slot."""
    return np.asarray(gap_m, float) - (np.asarray(speed_mps, float) - np.asarray(leader_speed_mps, float)) * elapsed_s


def cutin_conflicts(prev_leader_id: np.ndarray, leader_id: np.ndarray, ttc_s: np.ndarray, threshold_s: np.ndarray
                    ) -> np.ndarray:
    """(n,) bool: CAVs whose predecessor is a new vehicle now (not the one of the previous long-term slot, and not
    none) with Ξ < Ξ_th at that moment (MODEL 7.5). Arrays (n,) over the same CAVs; ids '' for none."""
    new = (leader_id != prev_leader_id) & (leader_id != "")
    return new & (np.asarray(ttc_s) < np.asarray(threshold_s))


COLLISION_TYPES = {"collision": "rear_end", "side": "lateral", "swap": "lateral", "junction": "junction",
                   "frontal": "other"}
"""SUMO's collision types → the classes of MODEL 7.5 (rear-end, lateral/lane change, junction; 'other' else)."""
COLLISION_CLASSES = ("rear_end", "lateral", "junction", "other")
INVOLVEMENT = ("cav_hdv", "cav_cav", "hdv_hdv")


class CollisionEvents:
    """Counts SUMO's collisions once per event (module docstring). :meth:`step` takes one step's reports."""

    def __init__(self) -> None:
        self._active: set[frozenset[str]] = set()

    def step(self, collisions: tuple[tuple[str, str, str], ...], is_cav: dict[str, bool]) -> list[tuple[str, str]]:
        """New events of one step: [(class, involvement)], from (collider, victim, SUMO type) reports and the role of
        each vehicle id (ids missing from ``is_cav`` count as HDVs, e.g. persons)."""
        now: dict[frozenset[str], str] = {}
        for collider, victim, kind in collisions:
            now.setdefault(frozenset((collider, victim)), kind)
        events = []
        for pair, kind in now.items():
            if pair in self._active:
                continue
            n_cav = sum(bool(is_cav.get(v, False)) for v in pair)
            events.append((COLLISION_TYPES.get(kind, "other"), ("hdv_hdv", "cav_hdv", "cav_cav")[n_cav]))
        self._active = set(now)
        return events


@dataclass(frozen=True)
class SlotSafety:
    """Per-CAV safety of one short-term slot; arrays (n,) for the n CAVs that have a leader."""

    ttc_s: np.ndarray
    threshold_s: np.ndarray
    risky: np.ndarray
    spacing_error_m: np.ndarray
    velocity_error_mps: np.ndarray


def evaluate(gap_m: np.ndarray, speed_mps: np.ndarray, leader_speed_mps: np.ndarray, cfg: SafetyConfig) -> SlotSafety:
    """All MODEL 7 quantities for n (CAV, leader) pairs, shapes (n,)."""
    ttc = time_to_collision_s(gap_m, speed_mps, leader_speed_mps)
    thr = risk_threshold_s(speed_mps, cfg)
    return SlotSafety(ttc, thr, ttc < thr, spacing_error_m(gap_m, speed_mps, cfg),
                      velocity_error_mps(speed_mps, leader_speed_mps))


@dataclass
class SafetyAccumulator:
    """Accumulates MODEL 7 statistics over a run (one accumulator per point of view: truth, CAV view)."""

    slot_s: float
    instances: int = 0
    risky: int = 0
    exposure_s: float = 0.0
    abs_spacing_error_sum_m: float = 0.0
    abs_velocity_error_sum_mps: float = 0.0
    _ttc_chunks: list[np.ndarray] = field(default_factory=list)

    def add(self, slot: SlotSafety, n_cavs: int) -> None:
        """Add one short-term slot: ``slot`` holds the CAVs with a leader, ``n_cavs`` counts all CAVs."""
        self.instances += int(slot.ttc_s.size)
        self.risky += int(np.count_nonzero(slot.risky))
        self.exposure_s += n_cavs * self.slot_s
        self.abs_spacing_error_sum_m += float(np.abs(slot.spacing_error_m).sum())
        self.abs_velocity_error_sum_mps += float(np.abs(slot.velocity_error_mps).sum())
        closing = slot.ttc_s[np.isfinite(slot.ttc_s)]
        if closing.size:
            self._ttc_chunks.append(closing.astype(np.float32))

    @property
    def closing_ttc_s(self) -> np.ndarray:
        """(n,) float64 the finite TTCs [s] of every closing instance so far (stored at float32)."""
        return np.concatenate(self._ttc_chunks).astype(float) if self._ttc_chunks else np.empty(0)

    def summary(self, prefix: str = "") -> dict[str, float]:
        """The MODEL 7.5 safety metrics, keys prefixed ``prefix`` (``view_`` for the CAVs' own view): CR ratio,
        TTC mean (clipped at :data:`TTC_CLIP_S`), median and 5th percentile [s], TET [s per vehicle-hour], instance
        counts, mean |spacing error| [m] and |velocity error| [m/s]."""
        ttc = self.closing_ttc_s
        risky_time_s = self.risky * self.slot_s
        vehicle_hours = self.exposure_s / 3600.0
        n = max(self.instances, 1)
        return {
            f"{prefix}cr_ratio": self.risky / self.instances if self.instances else 0.0,
            f"{prefix}ttc_mean_s": float(np.minimum(ttc, TTC_CLIP_S).mean()) if ttc.size else float("nan"),
            f"{prefix}ttc_median_s": float(np.median(ttc)) if ttc.size else float("nan"),
            f"{prefix}ttc_p05_s": float(np.percentile(ttc, 5)) if ttc.size else float("nan"),
            f"{prefix}tet_s_per_veh_h": risky_time_s / vehicle_hours if vehicle_hours > 0 else 0.0,
            f"{prefix}instances": self.instances,
            f"{prefix}closing_instances": int(ttc.size),
            f"{prefix}spacing_error_mean_m": self.abs_spacing_error_sum_m / n,
            f"{prefix}velocity_error_mean_mps": self.abs_velocity_error_sum_mps / n,
        }
