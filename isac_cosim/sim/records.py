"""What the co-simulation hands out besides decisions: per-slot records for observers, run counters and the
run summary (shared by the run and by ``isac-cosim replay``) and per-component timers."""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from typing import Protocol, runtime_checkable

import numpy as np

from isac_cosim import safety
from isac_cosim.radio.allocation import Allocation
from isac_cosim.radio.slot import RadioOutcome
from isac_cosim.safety import COLLISION_CLASSES, INVOLVEMENT
from isac_cosim.sim.types import Candidates, Controls, LeaderView
from isac_cosim.traffic.snapshot import TrafficSnapshot


@dataclass(frozen=True)
class LongSlotRecord:
    """What happened at the start of long-term slot τ (for observers)."""

    time_s: float
    snapshot: TrafficSnapshot
    vehicle_index: np.ndarray
    """(V,) stable integer index of every snapshot row (see ``registry.VehicleRegistry``)."""
    cav_rows: np.ndarray
    controls: Controls
    leader: LeaderView
    candidates: Candidates
    new_vehicles: list[tuple[int, str]]
    """Registry entries added in this slot: (index, SUMO id)."""
    bc_rows: np.ndarray
    """(n_cav, B) candidate CAV broadcasts (snapshot rows, −1 empty); ``bc_voi`` their long-term VoI."""
    bc_voi: np.ndarray


@dataclass(frozen=True)
class ShortSlotRecord:
    """One short-term slot (for observers). Rows ``veh_rows`` index the long-term snapshot."""

    time_s: float
    slot_index: int
    veh_rows: np.ndarray
    """(V_a,) snapshot rows of the vehicles that had RUs (the radio arrays below are over these)."""
    allocation: Allocation
    outcome: RadioOutcome
    request_cav_rows: np.ndarray
    request_target_rows: np.ndarray
    delivered_cav_rows: np.ndarray
    failed_cav_rows: np.ndarray
    truth: safety.SlotSafety
    truth_cav_rows: np.ndarray
    """(n,) snapshot rows of the CAVs with a leader (the rows of ``truth``)."""
    own: safety.SlotSafety
    own_cav_rows: np.ndarray
    """(n',) snapshot rows of the CAVs that know a leader (the rows of ``own``)."""
    n_cavs: int
    stats_delta: dict
    """Increments of the :class:`RunStats` counters during this slot (the long-term slot's VoI counters are
    included in its slot 0)."""


@runtime_checkable
class Observer(Protocol):
    """Receives the records of every slot (e.g. the MCAP recorder; a policy that is also an observer, such as a learned
    policy whose observation holds the previous slot's outcome, receives them after the others).

    The arrays in a record are handed over: the co-simulation never changes them afterwards, and observers must
    not change them either (a recorder may keep a long-term slot's records until the next one)."""

    def on_long_slot(self, record: LongSlotRecord) -> None:
        """The record of a long-term slot, after its decision (:meth:`CoSimulation.commit_long`)."""

    def on_short_slot(self, record: ShortSlotRecord) -> None:
        """The record of a short-term slot, after its radio and deliveries (:meth:`CoSimulation.commit_short`)."""


def run_summary(truth: safety.SafetyAccumulator, own_view: safety.SafetyAccumulator, stats: RunStats,
                roles: Sequence[str], sim_seconds: float, n_rsus: int) -> dict:
    """The summary of a run (MODEL 7 metrics from the ground truth and, prefixed ``view_``, from the CAVs' own view;
    radio/VoI statistics; vehicles seen by role ("CAV", "HDV", "other": other traffic such as bicycles, trams or
    pedestrians' vehicles), and the mean number in the network of each (``vehicles_mean``, ``cavs_mean``,
    ``hdvs_mean``) and the CAVs' mean speed ``cav_speed_mean_mps``; simulated seconds; RSU count). Used by the run
    and by replay."""
    out = {**truth.summary(), **own_view.summary("view_"), **stats.summary()}
    roles = list(roles)
    out.update(vehicles_seen=len(roles), cavs_seen=roles.count("CAV"), hdvs_seen=roles.count("HDV"),
               others_seen=roles.count("other"), sim_seconds=round(sim_seconds, 9), rsus=n_rsus)
    span = sim_seconds if sim_seconds > 0 else float("nan")
    speed = stats.cav_speed_seconds_m / stats.cav_seconds if stats.cav_seconds else float("nan")
    out.update(vehicles_mean=stats.vehicle_seconds / span, cavs_mean=stats.cav_seconds / span,
               hdvs_mean=stats.hdv_seconds / span, cav_speed_mean_mps=speed)
    return out


@dataclass
class RunStats:
    """Counters behind the radio and VoI part of the run summary."""

    items_requested: int = 0
    items_delivered: int = 0
    items_empty: int = 0
    deliveries_attempted: int = 0
    deliveries_failed: int = 0
    crb_theta_sum_rad2: float = 0.0
    crb_d_sum_m2: float = 0.0
    hdv_estimates_delivered: int = 0
    sum_rate_bps_total: float = 0.0
    short_slots: int = 0
    sensed_pairs: int = 0
    detected_pairs: int = 0
    voi_selected_sum_bits: float = 0.0
    voi_selected_count: int = 0
    collisions: int = 0
    """Collision events (a colliding pair counts once per event, MODEL 7.5), split below by class and involvement."""
    collisions_rear_end: int = 0
    collisions_lateral: int = 0
    collisions_junction: int = 0
    collisions_other: int = 0
    collisions_cav_hdv: int = 0
    collisions_cav_cav: int = 0
    collisions_hdv_hdv: int = 0
    vehicle_seconds: float = 0.0
    """Σ over long-term slots of (vehicles in the network) × Δ: the exposure behind collisions per vehicle-hour."""
    cav_seconds: float = 0.0
    """The same over CAVs (and below over HDVs): mean numbers in the network = these / simulated seconds."""
    hdv_seconds: float = 0.0
    cav_speed_seconds_m: float = 0.0
    """Σ over long-term slots of the CAVs' speeds × Δ (= metres driven): ``cav_speed_mean_mps`` = this / cav_seconds,
    the traffic-efficiency side of a safety result (a policy that crawls is not safer for free)."""
    teleports: int = 0
    cutin_conflicts: int = 0
    rear_instances: int = 0
    """(follower, CAV, short-term slot) instances with a follower (MODEL 7.5 rear CR)."""
    rear_risky: int = 0
    override_checked: int = 0
    """CAV long-term slots in which SUMO's realisation could be compared with the commanded motion (MODEL 7.2)."""
    override_slots: int = 0
    """... of which SUMO's speed or lateral position differed from the model's by more than the tolerance."""
    override_junction: int = 0
    """... of those, by cause (MODEL 7.4a): at a junction (on it, or within ``OVERRIDE_NEAR_M`` of a lane end that
    continues the route: SUMO's right of way), at the end of a lane that does not continue the route, other."""
    override_lane_end: int = 0
    override_other: int = 0
    cav_departed: int = 0
    """CAVs (and below HDVs) that entered the network, and those of them that reached the end of their route."""
    cav_arrived: int = 0
    hdv_departed: int = 0
    hdv_arrived: int = 0

    def __post_init__(self) -> None:
        self._voi_chunks: list[np.ndarray] = []

    def counters(self) -> dict[str, float]:
        """The counters (every field), by name."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def add_voi(self, bits: np.ndarray, count: bool = True) -> None:
        """Count the VoI of the items selected in one long-term slot (MODEL 8 ŝ_v). Values are kept at float32, the
        precision of the log's ``/voi/scores``, so that replay recomputes the same distribution. ``count=False``
        adds them to the distribution only (replay, whose counters come from ``/safety/metrics``)."""
        values = np.asarray(bits, np.float32).ravel()
        self._voi_chunks.append(values)
        if count:
            self.voi_selected_sum_bits += float(values.astype(np.float64).sum())
            self.voi_selected_count += int(values.size)

    def voi_distribution(self) -> dict[str, float]:
        """Median, 90th and 99th percentile and maximum of the selected VoI [bit] (NaN without selections)."""
        values = np.concatenate(self._voi_chunks).astype(np.float64) if self._voi_chunks else np.empty(0)
        if values.size == 0:
            return {k: float("nan") for k in ("median", "p90", "p99", "max")}
        p50, p90, p99 = np.percentile(values, [50, 90, 99])
        return {"median": float(p50), "p90": float(p90), "p99": float(p99), "max": float(values.max())}

    def add(self, delta: dict) -> None:
        """Add the counter increments ``delta`` ({field name: increment}, e.g. a record's ``stats_delta``)."""
        for k, v in delta.items():
            setattr(self, k, getattr(self, k) + v)

    def summary(self) -> dict[str, float]:
        """The radio, VoI and collision part of the run summary (``metrics.json``): delivery ratio, rate
        outage, mean CRBs [rad², m²], sum rate [Mbit/s], detection ratio, the selected VoI's mean and quantiles [bit],
        collisions (per vehicle-hour, by class and involvement, MODEL 7.5), rear CR ratio, SUMO override ratio
        (MODEL 7.2). Ratios without a denominator are NaN (undefined) or 0 (nothing to miss)."""
        nan = float("nan")
        return {
            "delivery_ratio": self.items_delivered / self.items_requested if self.items_requested else nan,
            "items_requested": self.items_requested,
            "items_delivered": self.items_delivered,
            "rate_outage": self.deliveries_failed / self.deliveries_attempted if self.deliveries_attempted else 0.0,
            "crb_theta_mean_rad2": (self.crb_theta_sum_rad2 / self.hdv_estimates_delivered
                                    if self.hdv_estimates_delivered else nan),
            "crb_d_mean_m2": self.crb_d_sum_m2 / self.hdv_estimates_delivered if self.hdv_estimates_delivered else nan,
            "hdv_estimates_delivered": self.hdv_estimates_delivered,
            "sum_rate_mbps": self.sum_rate_bps_total / self.short_slots / 1e6 if self.short_slots else 0.0,
            "detection_ratio": self.detected_pairs / self.sensed_pairs if self.sensed_pairs else nan,
            "voi_selected_mean_bits": (self.voi_selected_sum_bits / self.voi_selected_count
                                       if self.voi_selected_count else nan),
            **{f"voi_selected_{k}_bits": v for k, v in self.voi_distribution().items()},
            "voi_selected_count": self.voi_selected_count,
            "collisions": self.collisions,
            "collisions_per_veh_h": self.collisions / (self.vehicle_seconds / 3600.0) if self.vehicle_seconds else 0.0,
            **{f"collisions_{k}": getattr(self, f"collisions_{k}") for k in (*COLLISION_CLASSES, *INVOLVEMENT)},
            "cutin_conflicts": self.cutin_conflicts,
            "rear_cr_ratio": self.rear_risky / self.rear_instances if self.rear_instances else 0.0,
            "rear_instances": self.rear_instances,
            "sumo_override_ratio": self.override_slots / self.override_checked if self.override_checked else 0.0,
            **{f"override_{k}": getattr(self, f"override_{k}") / self.override_checked if self.override_checked
               else 0.0 for k in ("junction", "lane_end", "other")},
            "cav_arrival_ratio": self.cav_arrived / self.cav_departed if self.cav_departed else float("nan"),
            "hdv_arrival_ratio": self.hdv_arrived / self.hdv_departed if self.hdv_departed else float("nan"),
            "teleports": self.teleports,
        }

    def add_collisions(self, events: list[tuple[str, str]]) -> None:
        """Count collision events [(class, involvement)] (``safety.CollisionEvents``)."""
        self.collisions += len(events)
        for cls, who in events:
            setattr(self, f"collisions_{cls}", getattr(self, f"collisions_{cls}") + 1)
            setattr(self, f"collisions_{who}", getattr(self, f"collisions_{who}") + 1)


@dataclass
class Timers:
    """Wall-clock seconds per component (for ``scripts/bench_cosim.py``)."""

    seconds: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0
