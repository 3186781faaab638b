"""What the co-simulation asks of a policy, and what it hands it (MODEL 1, paper Algorithm 1).

``CoSimulation`` is policy-agnostic. Once per long-term slot it asks for CAV controls (u, α); in each of the T
short-term slots it asks for sensing requests β and for a radio plan (RU demand, scheduler weights and beams).
Heuristic baselines (``agents/baselines.py``) and learned agents (``agents/``) implement :class:`Policy`;
``agents/policy.py`` re-exports it for policy authors.

Every array is indexed by the CAV order of the view (``cav_ids``) or by the snapshot's vehicle rows, as noted.
Policies must base their decisions on the CAV's *own* view (``leader``, candidate estimates) — the ground truth
in ``snapshot`` is there for the vehicle's own state and for upper-bound baselines such as ``genie``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Protocol, runtime_checkable

import numpy as np

from isac_cosim.config import Config
from isac_cosim.traffic.snapshot import TrafficSnapshot


@dataclass(frozen=True)
class LeaderView:
    """What each CAV believes about its predecessor (MODEL 7.3): the nearest known vehicle ahead in its lane, from its
    tracks; arrays (n_cav,), NaN (values) / inf (variances, age) where it knows none.

    gap_m, gap_var_m2:           bumper-to-bumper gap estimate and its variance
    speed_mps, speed_var_m2ps2:  the predecessor's speed along the lane and its variance
    accel_mps2, accel_var_m2ps4: its acceleration along the lane and its variance (exact from a V2X broadcast, from
                                 the track filter otherwise)
    age_s:                       age of the newest information in the track
    source:                      (n_cav,) int8, bit 1 on-board, bit 2 V2X broadcast, bit 4 ISAC report
    lateral_speed_mps:           its speed across the lane (left positive)
    index:                       (n_cav,) int64 stable vehicle index of the believed predecessor (−1: none); an
                                 association by id (MODEL 7.3), so analyses can compare belief and truth
    """

    gap_m: np.ndarray
    gap_var_m2: np.ndarray
    speed_mps: np.ndarray
    speed_var_m2ps2: np.ndarray
    accel_mps2: np.ndarray
    age_s: np.ndarray
    source: np.ndarray
    accel_var_m2ps4: np.ndarray | None = None
    lateral_speed_mps: np.ndarray | None = None
    index: np.ndarray | None = None


SOURCE_ONBOARD = 1
SOURCE_V2X = 2
SOURCE_ISAC = 4


@dataclass(frozen=True)
class KnownVehicles:
    """The tracks of a set of CAVs at one time, packed by pair and sorted by (CAV, target).

    cav:          (P,) int64 position of the observing CAV in the caller's CAV order
    target_index: (P,) int64 stable index of the tracked vehicle
    x:            (P, 6) float64 state (x, y, ẋ, ẏ, ẍ, ÿ) predicted to the time asked for
    p:            (P, 6, 6) float64 its covariance
    length_m, width_m: (P,) float64 the vehicle's dimensions (measured with it)
    source:       (P,) int8 bits of the sources that updated the track within the timeout (1 on-board, 2 V2X,
                  4 ISAC)
    age_s:        (P,) float64 time since the last update
    """

    cav: np.ndarray
    target_index: np.ndarray
    x: np.ndarray
    p: np.ndarray
    length_m: np.ndarray
    width_m: np.ndarray
    source: np.ndarray
    age_s: np.ndarray

    @property
    def size(self) -> int:
        """P, the number of (CAV, target) tracks."""
        return int(self.cav.size)

    def take(self, sel: np.ndarray) -> KnownVehicles:
        """The tracks ``sel`` (a boolean mask (P,) or row indices), order kept."""
        return KnownVehicles(self.cav[sel], self.target_index[sel], self.x[sel], self.p[sel], self.length_m[sel],
                             self.width_m[sel], self.source[sel], self.age_s[sel])

    @classmethod
    def empty(cls) -> KnownVehicles:
        """No tracks (P = 0)."""
        z, f = np.zeros(0, np.int64), np.zeros(0)
        return cls(z, z, np.zeros((0, 6)), np.zeros((0, 6, 6)), f, f, np.zeros(0, np.int8), f)


@dataclass(frozen=True)
class Observers:
    """The pose of n observing CAVs (their own state: exact), arrays (n,): centre ``xy_m`` (n, 2), lane direction
    ``lane_heading_rad`` (heading minus the heading relative to the lane), ``lateral_offset_m`` from the lane centre,
    ``lane_width_m``, ``length_m``, ``speed_mps`` (along the lane)."""

    xy_m: np.ndarray
    lane_heading_rad: np.ndarray
    lateral_offset_m: np.ndarray
    lane_width_m: np.ndarray
    length_m: np.ndarray
    speed_mps: np.ndarray

    @classmethod
    def of(cls, snap: TrafficSnapshot, cav_rows: np.ndarray, heading_rel_rad: np.ndarray) -> Observers:
        """The poses of the CAVs at snapshot rows ``cav_rows`` (n,); ``heading_rel_rad`` (n,) their heading
        relative to the lane [rad], which gives the lane direction."""
        return cls(snap.pos_m[cav_rows, :2], snap.heading_rad[cav_rows] - heading_rel_rad,
                   snap.lateral_offset_m[cav_rows], snap.lane_width_m[cav_rows], snap.length_m[cav_rows],
                   snap.speed_mps[cav_rows])


@dataclass(frozen=True)
class Relative:
    """Known vehicles in their observer's lane frame (MODEL 7.4), arrays (P,) aligned with ``KnownVehicles``.

    gap_m:          bumper-to-bumper gap along the lane (target rear − observer front; negative when overlapping)
    gap_var_m2:     its variance
    lane_offset_m:  lateral offset of the target's centre from the observer's lane centre (left positive);
                    lane_offset_var_m2 its variance
    speed_mps:      the target's speed along the observer's lane; speed_var_m2ps2 its variance
    lateral_speed_mps: its speed across the lane (left positive); lateral_speed_var_m2ps2
    accel_mps2:     its acceleration along the lane; accel_var_m2ps4
    """

    gap_m: np.ndarray
    gap_var_m2: np.ndarray
    lane_offset_m: np.ndarray
    lane_offset_var_m2: np.ndarray
    speed_mps: np.ndarray
    speed_var_m2ps2: np.ndarray
    lateral_speed_mps: np.ndarray
    lateral_speed_var_m2ps2: np.ndarray
    accel_mps2: np.ndarray
    accel_var_m2ps4: np.ndarray


@dataclass(frozen=True)
class Candidates:
    """The HDVs the network offers each CAV to sense and report (MODEL 8), fixed for one long-term slot: the HDVs
    in RSU coverage ahead of it or alongside within Δq_th (``perception.share_range_m``) and
    ``perception.candidate_lateral_m`` of its axis (its lane and the neighbouring ones: predecessors and would-be
    cut-ins), smallest gap first.

    Which HDVs these are is the RSUs' acquisition (every vehicle in coverage is detected, MODEL 1: initial
    acquisition is not modelled); they are ordered by the best available estimate of the gap (the CAV's own track,
    else the network's, else the acquisition's). ``lateral_m``, ``speed_mps`` and ``lateral_speed_mps`` are the
    network's knowledge (its fresh tracks; NaN where it has none), never the truth.

    rows:       (n_cav, C) int64, snapshot rows of candidate HDVs, smallest gap first, −1 where empty
    distance_m: (n_cav, C) float64, bumper-to-bumper gap along the CAV's lane (negative alongside; inf where empty)
    ahead:      (n_cav, C) bool, the candidate is ahead (gap ≥ 0), not alongside
    tracked:    (n_cav, C) bool, the network has a fresh track of it
    lateral_m:  (n_cav, C) float64, its offset from the CAV's lane centre (network track; NaN untracked)
    speed_mps:  (n_cav, C) float64, its speed along the CAV's lane (network track; NaN untracked)
    lateral_speed_mps: (n_cav, C) float64, toward the left (network track; NaN untracked)
    voi_bits:   (n_cav, C) float64, short-term (spacing) VoI estimate (NaN where not estimated: fallback rule; all
                NaN where the policy does not use it, ``needs_spacing_voi``)
    selected:   (n_cav, C) bool, VoI ≥ DL_th (MODEL 8 ŝ_v)
    age_s:      (n_cav, C) float64, age of the CAV's information about the candidate (inf if none)
    ttc_s:      (n_cav, C) float64, TTC from the CAV's own speed and its own track of the candidate, else the
                network's (inf: not closing, or nobody tracks it)
    track_x:    (n_cav, C, 6) float64, the network's track of the candidate (x, y, ẋ, ẏ, ẍ, ÿ) predicted to the
                slot's start τ, what a report would deliver (MODEL 8.1 m_c); NaN where ``tracked`` is False
    track_p:    (n_cav, C, 6, 6) float64, its covariance (MODEL 8.1 Σ_c); NaN where ``tracked`` is False
    track_size_m: (n_cav, C, 2) float64, the (length, width) the network's track carries; NaN where not tracked
    """

    rows: np.ndarray
    distance_m: np.ndarray
    ahead: np.ndarray
    tracked: np.ndarray
    lateral_m: np.ndarray
    speed_mps: np.ndarray
    lateral_speed_mps: np.ndarray
    voi_bits: np.ndarray
    selected: np.ndarray
    age_s: np.ndarray
    ttc_s: np.ndarray
    track_x: np.ndarray | None = None
    track_p: np.ndarray | None = None
    track_size_m: np.ndarray | None = None


@dataclass(frozen=True)
class LongTermView:
    """Input of :meth:`Policy.long_term` at the start of long-term slot τ."""

    time_s: float
    snapshot: TrafficSnapshot
    cav_rows: np.ndarray
    """(n_cav,) int64 snapshot rows of the CAVs, in the order of every per-CAV array."""
    cav_ids: tuple[str, ...]
    leader: LeaderView
    heading_rel_rad: np.ndarray
    """(n_cav,) heading of each CAV relative to its lane (the actuation state ψ of MODEL 7)."""
    candidates: Candidates
    cav_broadcast_rows: np.ndarray
    """(n_cav, B) int64 rows of CAVs whose broadcasts are candidates, −1 where empty: column 0 the nearest CAV ahead
    in the CAV's lane (the network knows CAV states exactly), columns 1… the other nearest CAVs ahead or alongside."""
    cav_broadcast_voi_bits: np.ndarray
    """(n_cav, B) long-term VoI of those broadcasts (NaN where not estimated)."""
    config: Config
    known: KnownVehicles = field(default=None)  # type: ignore[assignment]
    """Each CAV's tracks at τ (MODEL 7.3): what its decisions may use about other vehicles."""
    relative: Relative = field(default=None)  # type: ignore[assignment]
    """``known`` in each CAV's lane frame (gaps, lane offsets, speeds along the lane)."""
    observers: Observers = field(default=None)  # type: ignore[assignment]
    """The CAVs' own poses (exact: a CAV knows itself)."""
    vehicle_index: np.ndarray = field(default=None)  # type: ignore[arg-type]
    """(V,) int64 stable index of every snapshot row (``KnownVehicles.target_index`` refers to it)."""
    last_rate_bps: np.ndarray = field(default=None)  # type: ignore[arg-type]
    """(V,) rate each vehicle got in the last short-term slot before τ (0 if none), snapshot rows."""


@dataclass(frozen=True)
class Controls:
    """Long-term decision: acceleration command u and steering α per CAV, (n_cav,) each, physical units."""

    u_mps2: np.ndarray
    alpha_rad: np.ndarray
    subscribe: np.ndarray | None = None
    """(n_cav, B) bool: which candidate CAV broadcasts each CAV receives this long-term slot (None = none)."""
    emergency: np.ndarray | None = None
    """(n_cav,) bool: the emergency rule of MODEL 7.4 fired; only these CAVs may brake beyond ``accel_min`` (down to
    ``traffic.dynamics.emergency_accel_mps2``). None = none."""
    voi_bits: np.ndarray | None = None
    """(n_cav, C) [bit]: the VoI this policy ranks the candidates by in this slot, where it is not the co-simulation's
    own (``Candidates.voi_bits``, the spacing VoI of MODEL 8), e.g. the decision VoI of MODEL 8.1; NaN = none. The
    run's distribution of selected VoI (VoI ≥ DL_th) and the log's ``/voi/scores`` record it instead. None = the
    co-simulation's own."""


@dataclass(frozen=True)
class ShortTermView:
    """Input of :meth:`Policy.requests` and :meth:`Policy.radio_plan` in short-term slot t of slot τ."""

    time_s: float
    slot_index: int
    short_slot_s: float
    snapshot: TrafficSnapshot
    veh_pos_m: np.ndarray
    """(V, 3) extrapolated vehicle antenna positions p(τ) + ṗ(τ)·tδ (MODEL 1), snapshot rows."""
    veh_vel_mps: np.ndarray
    cav_rows: np.ndarray
    cav_ids: tuple[str, ...]
    leader: LeaderView
    candidates: Candidates
    pending_items: np.ndarray
    """(n_cav,) int64 items already queued for each CAV this slot (V2X broadcasts it subscribed to)."""
    rsu_pos_m: np.ndarray
    rsu_axis: np.ndarray
    clusters: np.ndarray
    """(V, C) serving clusters (MODEL 5), snapshot rows."""
    last_rate_bps: np.ndarray
    """(V,) rate each vehicle got in the previous short-term slot (0 if none)."""
    sensing_budget: int
    """How many HDVs the RUs can illuminate this slot at ``radio.sense_rus`` RUs each (an upper bound)."""
    config: Config
    predict_u: Callable[[np.ndarray], np.ndarray] = field(repr=False, compare=False, default=None)  # type: ignore[assignment]
    """rows (n,) → (R, n) direction cosines toward the vehicles' predicted positions, as the RSUs' trackers see
    them (CAVs: their broadcasts; HDVs: the network's track, MODEL 1/6). Computed on demand."""

    age_fn: Callable[[], np.ndarray] = field(repr=False, compare=False, default=None)  # type: ignore[assignment]
    """() → (n_cav, C) age of each CAV's information about each candidate now (inf if none)."""

    predict_pos: Callable[[np.ndarray], np.ndarray] = field(repr=False, compare=False, default=None)  # type: ignore[assignment]
    """rows (n,) → (n, 3) antenna positions the RSUs' trackers predict for these vehicles now (what ``predict_u``
    steers at)."""

    @cached_property
    def candidate_age_s(self) -> np.ndarray:
        """(n_cav, C) age of information at this short-term slot (deliveries of earlier slots included)."""
        return self.age_fn()

    @cached_property
    def predicted_u(self) -> np.ndarray:
        """(R, V) predicted direction cosines for every vehicle (see ``predict_u``)."""
        return self.predict_u(np.arange(self.snapshot.n_vehicles))


@dataclass(frozen=True)
class RadioPlan:
    """Short-term radio decision: RU demand, scheduler weights, beams and radio mode; snapshot rows (V,).

    demand_ru:   (V,) int64 RUs wanted per vehicle (CAVs: downlink; HDVs: sensing-only beams)
    weight:      (V,) float64 priority for the request-weighted scheduler (ignored by round robin)
    beam:        beam kind ('angle_mrt', 'csi_mrt', 'zf', 'single_rsu')
    steer_offset_u: (R, V) offset added to the predicted direction cosine (angle-MRT), or None
    power_scale: (R, V) per-RU power share in [0, 1] of P_r/K, or None (full power)
    """

    demand_ru: np.ndarray
    weight: np.ndarray
    beam: str = "angle_mrt"
    steer_offset_u: np.ndarray | None = None
    power_scale: np.ndarray | None = None
    items: np.ndarray | None = None
    """(V,) items each CAV expects this slot (the rate each needs; used by the ``liu``/``dou`` modes)."""
    mode: str = "ofdma"
    """'ofdma' (MODEL 5), 'liu' (sensing overlays, MODEL 12 liu_lite) or 'dou' (NOMA pairs, MODEL 12 dou_lite);
    see ``isac_cosim/radio/procedures.py``."""
    overlay_targets: np.ndarray | None = None
    """(L,) rows of the vehicles the ``liu`` mode's sensing beams illuminate (in round robin per RSU)."""
    doppler: bool = True
    """False: the network's tracks get speeds by differencing positions (benchmarks without Doppler)."""


def needs_spacing_voi(policy: object) -> bool:
    """Whether the co-simulation estimates the spacing VoI of the HDV candidates (MODEL 8, ``Candidates.voi_bits``
    and ``selected``) for ``policy``: yes unless the policy declares ``spacing_voi = False`` (none of its decisions
    reads them, e.g. ``voi_decision``, which ranks by the decision VoI of MODEL 8.1 and hands it back in
    ``Controls.voi_bits``). The CAV broadcasts' VoI is always estimated."""
    return bool(getattr(policy, "spacing_voi", True))


@runtime_checkable
class Policy(Protocol):
    """A decision policy: heuristic baseline or learned agent (ARCHITECTURE agents/policy.py)."""

    name: str

    def reset(self, seed: int) -> None:
        """Start an episode; all randomness must come from ``seed``."""

    def long_term(self, view: LongTermView) -> Controls:
        """CAV controls (u, α) for long-term slot τ, and the V2X broadcasts each CAV subscribes to."""

    def requests(self, view: ShortTermView) -> np.ndarray:
        """β: (n_cav, C) bool, which candidates each CAV requests a sensing report of in this slot."""

    def radio_plan(self, view: ShortTermView, requests: np.ndarray) -> RadioPlan:
        """RU demand, weights and beams for this slot, given the requests."""


@runtime_checkable
class ReportsRunMetrics(Protocol):
    """A policy that reports its own entries of a run's ``metrics.json`` (e.g. a learned policy: its base, its action
    settings and the residual's activity, MODEL 14.6)."""

    def run_metrics(self) -> dict:
        """The policy's metrics of the run so far (JSON values)."""
