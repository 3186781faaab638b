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

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from isac_cosim.config import Config
from isac_cosim.traffic.snapshot import TrafficSnapshot


@dataclass(frozen=True)
class LeaderView:
    """What each CAV believes about its predecessor (MODEL 7); arrays (n_cav,), NaN where unknown.

    gap_m, gap_var_m2:         bumper-to-bumper gap estimate and its variance
    speed_mps, speed_var_m2ps2: the leader's speed estimate and its variance
    accel_mps2, accel_var_m2ps4: the leader's acceleration and its variance: exact from a V2X broadcast, from the
                               network's track in an ISAC report; NaN/inf where neither reached the CAV (the
                               on-board sensor measures gap and speed only)
    age_s:                     age of the newest information used
    source:                    (n_cav,) int8, bit 1 on-board, bit 2 V2X broadcast, bit 4 ISAC report
    """

    gap_m: np.ndarray
    gap_var_m2: np.ndarray
    speed_mps: np.ndarray
    speed_var_m2ps2: np.ndarray
    accel_mps2: np.ndarray
    age_s: np.ndarray
    source: np.ndarray
    accel_var_m2ps4: np.ndarray | None = None


SOURCE_ONBOARD = 1
SOURCE_V2X = 2
SOURCE_ISAC = 4


@dataclass(frozen=True)
class Candidates:
    """The HDVs a CAV may ask the RSUs to sense and report (MODEL 8), fixed for one long-term slot: the HDVs
    ahead of it within Δq_th (``perception.share_range_m``) and ``perception.candidate_lateral_m`` of its axis
    (its lane and the neighbouring ones: leaders and would-be cut-ins), smallest gap first.

    rows:       (n_cav, C) int64, snapshot rows of candidate HDVs, smallest gap first, −1 where empty
    distance_m: (n_cav, C) float64, bumper-to-bumper gap along the CAV's heading (inf where empty)
    ahead:      (n_cav, C) bool, a candidate is present (every candidate is ahead)
    voi_bits:   (n_cav, C) float64, short-term VoI estimate (NaN where not estimated)
    selected:   (n_cav, C) bool, VoI ≥ DL_th (MODEL 8 ŝ_v)
    age_s:      (n_cav, C) float64, age of the CAV's information about the candidate (inf if none)
    ttc_s:      (n_cav, C) float64, ground-truth-free TTC estimate from the CAV's view (inf if not closing)
    """

    rows: np.ndarray
    distance_m: np.ndarray
    ahead: np.ndarray
    voi_bits: np.ndarray
    selected: np.ndarray
    age_s: np.ndarray
    ttc_s: np.ndarray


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
    """(n_cav, B) int64 rows of CAVs whose broadcasts are candidates (leader first), −1 where empty."""
    cav_broadcast_voi_bits: np.ndarray
    """(n_cav, B) long-term VoI of those broadcasts (NaN where not estimated)."""
    config: Config


@dataclass(frozen=True)
class Controls:
    """Long-term decision: acceleration command u and steering α per CAV, (n_cav,) each, physical units."""

    u_mps2: np.ndarray
    alpha_rad: np.ndarray
    subscribe: np.ndarray | None = None
    """(n_cav, B) bool: which candidate CAV broadcasts each CAV receives this long-term slot (None = none)."""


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
    predict_u: Callable[[np.ndarray], np.ndarray] = field(repr=False, compare=False, default=None)
    """rows (n,) → (R, n) direction cosines toward the vehicles' predicted positions, as the RSUs' trackers see
    them (CAVs: their broadcasts; HDVs: the network's track, MODEL 1/6). Computed on demand."""

    age_fn: Callable[[], np.ndarray] = field(repr=False, compare=False, default=None)
    """() → (n_cav, C) age of each CAV's information about each candidate now (inf if none)."""

    predict_pos: Callable[[np.ndarray], np.ndarray] = field(repr=False, compare=False, default=None)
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
    see ``isac_cosim/radio_modes.py``."""
    overlay_targets: np.ndarray | None = None
    """(L,) rows of the vehicles the ``liu`` mode's sensing beams illuminate (in round robin per RSU)."""
    doppler: bool = True
    """False: the network's tracks get speeds by differencing positions (benchmarks without Doppler)."""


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
