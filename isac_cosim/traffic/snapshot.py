"""The traffic state handed to the rest of the system once per long-term slot (MODEL 1, 2, 7).

A :class:`TrafficSnapshot` holds one row per vehicle in the network, keyed by SUMO id. Rows are in the order the
backend returns them; every consumer that keeps state across slots keys it by ``ids``, never by row.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from isac_cosim.traffic.roles import DEFAULT_VCLASS, ROAD_VEHICLE_CLASSES

if TYPE_CHECKING:
    from isac_cosim.traffic.junctions import JunctionMap

HDV = 0
CAV = 1


@dataclass(frozen=True)
class TrafficEvents:
    """What happened during the last SUMO step (ids are SUMO vehicle ids)."""

    departed: tuple[str, ...] = ()
    arrived: tuple[str, ...] = ()
    teleport_start: tuple[str, ...] = ()
    teleport_end: tuple[str, ...] = ()
    collisions: tuple[tuple[str, str, str], ...] = ()
    """(collider, victim, type) as reported by SUMO's collision detection."""


@dataclass(frozen=True)
class TrafficSnapshot:
    """Vehicle states at the start of long-term slot τ.

    Arrays (V = number of vehicles in the network):

    * ``ids``: (V,) object, SUMO vehicle ids.
    * ``is_cav``: (V,) bool, role of each vehicle (MODEL 7: CAVs are controlled, HDVs are driven by SUMO).
    * ``vtype``: (V,) object, SUMO vType ids.
    * ``pos_m``: (V, 3) float64, vehicle centre (x, y, z) in network coordinates; z is the road height.
    * ``speed_mps``: (V,) float64, longitudinal speed along the lane, as SUMO realised it.
    * ``accel_mps2``: (V,) float64, acceleration SUMO realised in the last step (not the command).
    * ``heading_rad``: (V,) float64, direction of travel, counter-clockwise from +x.
    * ``lane_id``: (V,) object, SUMO lane ids; ``lane_index``: (V,) int64, index of the lane on its edge.
    * ``lateral_offset_m``: (V,) float64, offset from the lane centre (positive to the left).
    * ``length_m``: (V,) float64.
    * ``leader_index``: (V,) int64, row of the nearest vehicle ahead in the same lane, −1 if none or not queried.
    * ``leader_id``: (V,) object, SUMO id of that vehicle, '' if none.
    * ``gap_m``: (V,) float64, bumper-to-bumper gap to the leader Δq (MODEL 7), +inf if none.
    * ``allowed_speed_mps``: (V,) float64, the speed SUMO would drive freely (lane limit × speed factor, vType
      maximum); NaN where not queried.
    * ``width_m``: (V,) float64, vehicle width (with ``length_m`` the rectangle that occludes, MODEL 7.3).
    * ``lane_center_m``: (V,) float64, lateral coordinate of the centre of the vehicle's lane, measured from the
      right edge of its edge (lane 0); ``lane_center_m + lateral_offset_m`` is the vehicle's lateral position on
      the road, continuous across lane changes. ``lane_width_m``: (V,) float64, the width of its lane (map data).
    * ``tls_distance_m``: (V,) float64, distance to the stop line of the next traffic light on the route, +inf if
      none; ``tls_state``: (V,) object, its signal ('r', 'y', 'g', 'G', ...; '' if none). Signal phase and timing
      reach CAVs over V2X (MODEL 7.2); HDV rows hold +inf / ''.
    * ``follower_index``: (V,) int64, row of the nearest vehicle behind in the same lane (−1 if none);
      ``follower_gap_m``: (V,) float64, its bumper-to-bumper gap (+inf if none). Queried for CAVs (the rear CR ratio
      of MODEL 7.5).

    * ``vclass``: (V,) object, SUMO vehicle classes (``passenger``, ``bus``, ``rail``, ``bicycle``, ...). Rows whose
      class is not a road vehicle (``traffic/roles.py``) are other traffic: never CAVs, and not HDVs either,
      though they move, occlude and can be sensed. Backends that know no classes leave it out: every row is then
      ``passenger``.
    * ``route_lanes_m``: (V, K) float64, for a CAV on a normal edge with K ≥ its edge's lane count, the distance
      along its route it can drive from where it is in each lane of its edge (by lane index) without a lane change
      (``traffic/lanemap.py``: ∞ far enough, −∞ a lane its class may not use, NaN no such lane / not a CAV / on a
      junction); the CAV's navigation map and own route (MODEL 7.4a), no other vehicle in it. Backends without a
      map leave it out: (V, 0). ``lane_end_m``: (V,) float64, a CAV's distance from its front to the end of its lane
      (+inf where not known: HDVs, backends without a map).
    * ``junction_link``: (V,) int64, for a CAV on a normal edge, the index of the unsignalised-junction link from its
      lane to the next edge of its route in ``junctions`` (``traffic/junctions.py``: the junction's right of way and
      the foe lanes of the link; MODEL 7.4b), −1 where none (a lane that does not connect, a signal, the route's
      last edge, not a CAV, backends without a map). ``junctions``: that table (``JunctionMap``, the map, shared by
      all snapshots of a run) or None.

    Leaders, followers, allowed speeds and traffic lights are queried for CAVs (the vehicles whose safety is
    measured, MODEL 7); HDV rows hold −1 / '' / +inf / NaN there.
    """

    time_s: float
    ids: np.ndarray
    is_cav: np.ndarray
    vtype: np.ndarray
    pos_m: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    heading_rad: np.ndarray
    lane_id: np.ndarray
    lane_index: np.ndarray
    lateral_offset_m: np.ndarray
    length_m: np.ndarray
    leader_index: np.ndarray
    leader_id: np.ndarray
    gap_m: np.ndarray
    allowed_speed_mps: np.ndarray
    width_m: np.ndarray
    lane_center_m: np.ndarray
    lane_width_m: np.ndarray
    tls_distance_m: np.ndarray
    tls_state: np.ndarray
    follower_index: np.ndarray
    follower_gap_m: np.ndarray
    events: TrafficEvents = field(default_factory=TrafficEvents)
    vclass: np.ndarray = None  # type: ignore[assignment]  # filled in __post_init__ when not given
    route_lanes_m: np.ndarray = None  # type: ignore[assignment]  # filled in __post_init__ when not given
    lane_end_m: np.ndarray = None  # type: ignore[assignment]  # filled in __post_init__ when not given
    junction_link: np.ndarray = None  # type: ignore[assignment]  # filled in __post_init__ when not given
    junctions: JunctionMap | None = None

    def __post_init__(self) -> None:
        if self.vclass is None:
            object.__setattr__(self, "vclass", np.full(self.ids.shape[0], DEFAULT_VCLASS, dtype=object))
        if self.route_lanes_m is None:
            object.__setattr__(self, "route_lanes_m", np.zeros((self.ids.shape[0], 0)))
        if self.lane_end_m is None:
            object.__setattr__(self, "lane_end_m", np.full(self.ids.shape[0], np.inf))
        if self.junction_link is None:
            object.__setattr__(self, "junction_link", np.full(self.ids.shape[0], -1, np.int64))

    @property
    def n_vehicles(self) -> int:
        """V, the number of vehicles (rows) in the snapshot."""
        return int(self.ids.shape[0])

    def role_labels(self) -> np.ndarray:
        """(V,) object: ``"CAV"``, ``"HDV"``, or ``"other"`` for a class that is not a road vehicle (other traffic)."""
        road = np.isin(self.vclass, list(ROAD_VEHICLE_CLASSES))
        return np.where(self.is_cav, "CAV", np.where(road, "HDV", "other")).astype(object)

    @property
    def velocity_mps(self) -> np.ndarray:
        """(V, 3) velocity vector (horizontal; the road height is taken as constant over a slot)."""
        v = np.zeros((self.n_vehicles, 3))
        v[:, 0] = self.speed_mps * np.cos(self.heading_rad)
        v[:, 1] = self.speed_mps * np.sin(self.heading_rad)
        return v

    def index_of(self, vehicle_ids: np.ndarray | list[str]) -> np.ndarray:
        """Rows of the given SUMO ids (−1 where absent)."""
        lookup = {vid: i for i, vid in enumerate(self.ids.tolist())}
        return np.array([lookup.get(v, -1) for v in vehicle_ids], dtype=np.int64)


def empty_snapshot(time_s: float = 0.0) -> TrafficSnapshot:
    """A snapshot with no vehicles."""
    o = np.empty(0, dtype=object)
    f = np.empty(0)
    i = np.empty(0, np.int64)
    return TrafficSnapshot(time_s, o, np.empty(0, bool), o, np.empty((0, 3)), f, f, f, o, i, f, f, i, o, f, f, f, f, f,
                           f, o, i, f)


def leader_rows(ids: np.ndarray, leader_id: np.ndarray) -> np.ndarray:
    """Map leader ids to rows of ``ids`` (−1 for '' or for a leader not in the snapshot). Shapes (V,)."""
    lookup = {vid: i for i, vid in enumerate(ids.tolist())}
    return np.fromiter((lookup.get(lead, -1) for lead in leader_id.tolist()), dtype=np.int64, count=len(leader_id))
