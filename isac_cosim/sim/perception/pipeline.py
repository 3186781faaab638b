"""What each CAV knows, and what the network knows (MODEL 6, 7.3): the perception side of the co-simulation.

:class:`Perception` composes

* the on-board sensors of every CAV (``onboard.OnboardSensors``: field of view, occlusion, noise, confirmation),
* each CAV's tracks (``knowledge.Knowledge``), fused from its on-board measurements, delivered ISAC reports and
  received V2X broadcasts, each aged by its latency, and
* the network's tracks (``network.NetworkTracks``), fused from the RSUs' detections: what ISAC reports carry and
  what the beams steer at.

Once per long-term slot :meth:`Perception.observe` takes the on-board measurements and drops stale tracks;
:meth:`Perception.known` hands out each CAV's knowledge at the slot's start (:class:`~knowledge.KnownVehicles`),
from which :func:`relative_to` derives the lane-frame quantities (gaps, lateral offsets, closing speeds) and
:func:`leader_view` the in-lane predecessor each CAV believes it has. Deliveries within the short-term slots go
through :meth:`Perception.receive_reports` and :meth:`Perception.receive_broadcasts`.
"""

from __future__ import annotations

import numpy as np

from isac_cosim.config import PerceptionConfig
from isac_cosim.sim.perception import tracking
from isac_cosim.sim.perception.knowledge import Knowledge
from isac_cosim.sim.perception.network import NetworkTracks
from isac_cosim.sim.perception.onboard import OnboardMeasurements, OnboardSensors
from isac_cosim.sim.types import SOURCE_ISAC, SOURCE_ONBOARD, SOURCE_V2X, KnownVehicles, LeaderView, Observers, Relative
from isac_cosim.traffic.roadmap import RoadMap
from isac_cosim.traffic.snapshot import TrafficSnapshot

V2X_POSITION_STD_M = 0.01
"""A broadcast is the sender's own state (exact up to this, so the filter stays well conditioned) [m]."""
V2X_SPEED_STD_MPS = 0.01
V2X_ACCEL_STD_MPS2 = 0.05
"""The broadcast acceleration is the sender's command u; its lagged realisation differs a little [m/s²]."""
V2X_COVARIANCE = np.diag([V2X_POSITION_STD_M**2] * 2 + [V2X_SPEED_STD_MPS**2] * 2 + [V2X_ACCEL_STD_MPS2**2] * 2)
"""(6, 6) covariance of a broadcast state at its sending time."""
IDENTITY = np.eye(6)
"""H of a full-state item (ISAC report, V2X broadcast)."""


class Perception:
    """Per-CAV knowledge, on-board sensors and network tracks (module docstring)."""

    def __init__(self, cfg: PerceptionConfig, rng: np.random.Generator, antenna_height_m: float = 1.5,
                 road_map: RoadMap | None = None) -> None:
        self.cfg = cfg
        self.onboard = OnboardSensors(cfg, rng)
        self.knowledge = Knowledge(cfg.track_jerk_psd, cfg.track_timeout_s, road_map=road_map,
                                   lateral_psd=cfg.track_lateral_jerk_psd)
        self.tracks = NetworkTracks(cfg.track_jerk_psd, cfg.track_timeout_s, antenna_height_m, road_map=road_map,
                                    lateral_psd=cfg.track_lateral_jerk_psd,
                                    lateral_speed_var=cfg.track_lateral_speed_std_mps**2)
        self.last_onboard: OnboardMeasurements | None = None

    def observe(self, snap: TrafficSnapshot, cav_rows: np.ndarray, vehicle_index: np.ndarray) -> None:
        """Start of a long-term slot: drop stale tracks, fuse the on-board measurements (MODEL 7.3)."""
        self.knowledge.drop_stale(snap.time_s)
        m = self.onboard.measure(snap, cav_rows, vehicle_index)
        self.last_onboard = m
        self.knowledge.fuse(vehicle_index[cav_rows[m.cav]], vehicle_index[m.target], snap.time_s, m.z,
                            tracking.H_POSITION_VELOCITY, m.covariance, SOURCE_ONBOARD, snap.length_m[m.target],
                            snap.width_m[m.target])

    def known(self, snap: TrafficSnapshot, cav_rows: np.ndarray, vehicle_index: np.ndarray) -> KnownVehicles:
        """Every CAV's live tracks at the snapshot time (``cav`` = position in ``cav_rows``)."""
        return self.knowledge.view(vehicle_index[cav_rows], snap.time_s)

    def receive_reports(self, cav_index: np.ndarray, target_index: np.ndarray, time_s: float,
                        max_age_s: float) -> np.ndarray:
        """Deliver ISAC reports: CAV ``cav_index[i]`` receives the network's track of ``target_index[i]``, predicted to
        ``time_s`` with its covariance. Returns (n,) bool: the network had a fresh track (else the report is
        empty)."""
        fresh, x, p = self.tracks.predict_fresh(target_index, time_s, max_age_s)
        if x.shape[0]:
            every = x.shape[0] == fresh.size
            t = np.asarray(target_index) if every else np.asarray(target_index)[fresh]
            self.knowledge.fuse(np.asarray(cav_index) if every else np.asarray(cav_index)[fresh], t, time_s, x,
                                IDENTITY, p, SOURCE_ISAC, self.tracks.length[t], self.tracks.width[t])
        return fresh

    def receive_broadcasts(self, cav_index: np.ndarray, sender_index: np.ndarray, state: np.ndarray, sent_s: float,
                           time_s: float, length_m: np.ndarray, width_m: np.ndarray) -> None:
        """Deliver V2X broadcasts: ``state`` (n, 6) of each sender at ``sent_s`` (its exact position, velocity and
        acceleration command), aged to ``time_s`` at constant acceleration."""
        if len(cav_index) == 0:
            return
        r = np.broadcast_to(V2X_COVARIANCE, (len(cav_index), 6, 6))
        x, p = tracking.predict(state, r, np.full(len(cav_index), time_s - sent_s), self.cfg.track_jerk_psd)
        self.knowledge.fuse(cav_index, sender_index, time_s, x, IDENTITY, p, SOURCE_V2X, length_m, width_m)

    def knowledge_age_s(self, time_s: float, cav_index: np.ndarray, target_index: np.ndarray) -> np.ndarray:
        """Age of each CAV's information about each target (inf if none), shape (n,)."""
        return self.knowledge.age(cav_index, target_index, time_s)

    def forget(self, vehicle_index: np.ndarray) -> None:
        """Drop every track involving these vehicles (they left the network)."""
        self.knowledge.forget(vehicle_index)
        self.tracks.forget(vehicle_index)


def relative_to(known: KnownVehicles, obs: Observers) -> Relative:
    """The lane-frame quantities of each known vehicle seen by its observer (``known.cav`` indexes ``obs``)."""
    c = known.cav
    heading = obs.lane_heading_rad[c]
    rel_x = known.x.copy()
    rel_x[:, :2] -= obs.xy_m[c]
    f = tracking.along_track(rel_x, known.p, heading)
    gap = f["s_m"] - 0.5 * (known.length_m + obs.length_m[c])
    return Relative(gap, f["s_m_var"], f["q_m"] + obs.lateral_offset_m[c], f["q_m_var"], f["vs_mps"],
                    f["vs_mps_var"], f["vq_mps"], f["vq_mps_var"], f["as_mps2"], f["as_mps2_var"])


OVERLAP_TOLERANCE_M = 1.0
"""A vehicle estimated in the observer's lane counts as ahead while its gap exceeds −this: more overlap is physically
a collision, and in practice a neighbour whose lateral position is poorly known."""
CONFIDENT_IN_LANE = 1.2816
"""A vehicle is confidently in the lane when its centre lies this many standard deviations inside the lane edge
(a one-sided probability of 0.9)."""


def in_lane_ahead(rel: Relative, known: KnownVehicles, obs: Observers) -> np.ndarray:
    """(P,) bool: known vehicles ahead (gap > −:data:`OVERLAP_TOLERANCE_M`) whose estimated centre lies in the
    observer's lane (|lane offset| < half its width)."""
    return (np.abs(rel.lane_offset_m) < 0.5 * obs.lane_width_m[known.cav]) & (rel.gap_m > -OVERLAP_TOLERANCE_M)


def confidently_in_lane(rel: Relative, known: KnownVehicles, obs: Observers) -> np.ndarray:
    """(P,) bool: the lane assignment holds with probability ≥ 0.9 under the track's lateral variance."""
    margin = 0.5 * obs.lane_width_m[known.cav] - np.abs(rel.lane_offset_m)
    return margin >= CONFIDENT_IN_LANE * np.sqrt(np.maximum(rel.lane_offset_var_m2, 0.0))


def leader_view(known: KnownVehicles, rel: Relative, obs: Observers, n_cav: int) -> LeaderView:
    """Each CAV's belief about its predecessor: the nearest known vehicle ahead in its lane (NaN/inf where none)."""
    ahead = np.flatnonzero(in_lane_ahead(rel, known, obs))
    nan = np.full(n_cav, np.nan)
    out = {k: nan.copy() for k in ("gap", "gap_var", "speed", "speed_var", "accel", "accel_var", "lat_speed")}
    age = np.full(n_cav, np.inf)
    source = np.zeros(n_cav, np.int8)
    index = np.full(n_cav, -1, np.int64)
    if ahead.size:
        order = np.lexsort((rel.gap_m[ahead], known.cav[ahead]))
        ahead = ahead[order]
        first = ahead[np.unique(known.cav[ahead], return_index=True)[1]]
        c = known.cav[first]
        for key, arr in (("gap", rel.gap_m), ("gap_var", rel.gap_var_m2), ("speed", rel.speed_mps),
                         ("speed_var", rel.speed_var_m2ps2), ("accel", rel.accel_mps2),
                         ("accel_var", rel.accel_var_m2ps4), ("lat_speed", rel.lateral_speed_mps)):
            out[key][c] = arr[first]
        age[c] = known.age_s[first]
        source[c] = known.source[first]
        index[c] = known.target_index[first]
    return LeaderView(out["gap"], np.where(np.isnan(out["gap_var"]), np.inf, out["gap_var"]), out["speed"],
                      np.where(np.isnan(out["speed_var"]), np.inf, out["speed_var"]), out["accel"], age, source,
                      np.where(np.isnan(out["accel_var"]), np.inf, out["accel_var"]), out["lat_speed"],
                      index)


def v2x_states(snap: TrafficSnapshot, rows: np.ndarray, accel_cmd_mps2: np.ndarray) -> np.ndarray:
    """(n, 6) broadcast states of the CAVs at ``rows``: their exact position and velocity, and the acceleration they
    commanded along their heading (a CAV knows itself)."""
    h = np.stack([np.cos(snap.heading_rad[rows]), np.sin(snap.heading_rad[rows])], axis=1)
    return np.concatenate([snap.pos_m[rows, :2], snap.velocity_mps[rows, :2],
                           np.asarray(accel_cmd_mps2, float)[:, None] * h], axis=1)


__all__ = ["KnownVehicles", "Observers", "Perception", "Relative", "SOURCE_ISAC", "SOURCE_ONBOARD", "SOURCE_V2X",
           "confidently_in_lane", "in_lane_ahead",
           "leader_view", "relative_to", "v2x_states"]
