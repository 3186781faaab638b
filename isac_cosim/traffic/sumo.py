"""The libsumo backend: one SUMO simulation in this process, stepped once per long-term slot (MODEL 1).

SUMO is started from the real binary found by ``sumolib.checkBinary("sumo")`` with a fixed seed. Vehicle state is
read through libsumo variable subscriptions set up once per vehicle at departure, so a step costs one
``simulationStep`` plus one ``getAllSubscriptionResults``; leaders and allowed speeds are subscribed for CAVs
only; each vehicle's vType and vClass are read once, at departure, and only road vehicles can be CAVs
(``traffic/roles.py``). A ``.sumocfg`` with sumo-gui options starts from a headless copy (``traffic/headless.py``).
CAVs get their motion from :class:`isac_cosim.traffic.kinematics.CavDynamics` through ``setSpeed`` and
``changeSublane`` (the choice is explained in ``kinematics.py``); HDVs are SUMO's own and react to the CAVs.

libsumo supports one simulation per process; :class:`SumoBackend` refuses to start a second one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import repeat
from operator import itemgetter
from pathlib import Path

import numpy as np

from isac_cosim.errors import ScenarioError
from isac_cosim.traffic.headless import headless_config
from isac_cosim.traffic.junctions import JunctionMap
from isac_cosim.traffic.lanemap import RouteLaneMap
from isac_cosim.traffic.roles import RoleMarker
from isac_cosim.traffic.scenario import Scenario
from isac_cosim.traffic.snapshot import TrafficEvents, TrafficSnapshot

CAV_LANE_CHANGE_MODE_SUMO = 0b0000_0000_0001
"""SUMO lane-change-mode bits for CAVs without their own lane changes (``control.lane_change: false``, the default;
MODEL 7.2): strategic lane changes only where the route needs them and they do not conflict with TraCI (counted by
``sumo_override_ratio`` when they happen), no cooperative, speed-gain, keep-right or sublane-alignment changes of
SUMO's own, and TraCI's sublane requests executed without SUMO's collision avoidance (bits 8-9 = 0)."""

CAV_LANE_CHANGE_MODE = 0b0000_0000_0000
"""SUMO lane-change-mode bits for CAVs that change lanes themselves (``control.lane_change: true``; MODEL 7.2,
7.4a): no lane-change decision of SUMO's own (no strategic, cooperative, speed-gain, keep-right or sublane-alignment
change: every lane change is the CAV's, ``control/lanes.py``), and TraCI's sublane requests executed without SUMO's
collision avoidance (bits 8-9 = 0): SUMO does not veto a CAV's lateral command from the ground truth."""

_ACTIVE: list[SumoBackend] = []


def simulation_active() -> bool:
    """Whether this process already runs a libsumo simulation (libsumo supports one per process)."""
    return bool(_ACTIVE)


def _libsumo():
    import libsumo

    return libsumo


class SumoBackend:
    """libsumo backend implementing :class:`isac_cosim.traffic.backend.TrafficBackend`."""

    def __init__(self, scenario: Scenario, roles: RoleMarker, *, seed: int, step_length_s: float,
                 lateral_resolution_m: float | None, cav_speed_mode: int = 25, collision_action: str = "warn",
                 car_following: str = "", warmup_s: float = 0.0, leader_lookahead_m: float = 200.0,
                 follower_lookback_m: float = 100.0,
                 cav_max_speed_lat_mps: float = 5.0, extra_args: Sequence[str] = (), log_file: Path | None = None,
                 cav_lane_changes: bool = False, cav_navigation: bool = False):
        """``cav_lane_changes``: the CAVs make every lane change themselves (lane-change mode 0, else SUMO's strategic
        changes stay on); ``cav_navigation``: the snapshot carries each CAV's route lanes, lane end and junction link
        (``control.lane_change`` or ``control.junction_yield``; off, none of it is computed)."""
        self.scenario = scenario
        self.roles = roles
        self.seed = seed
        self.step_length_s = step_length_s
        self.lateral_resolution_m = lateral_resolution_m
        self.lateral_enabled = bool(lateral_resolution_m)
        self.cav_speed_mode = cav_speed_mode
        self.collision_action = collision_action
        self.car_following = car_following
        self.warmup_s = warmup_s
        self.leader_lookahead_m = leader_lookahead_m
        self.follower_lookback_m = follower_lookback_m
        self.cav_max_speed_lat_mps = cav_max_speed_lat_mps
        self.extra_args = tuple(extra_args)
        self.log_file = log_file
        self.cav_lane_changes = cav_lane_changes
        self.cav_navigation = cav_navigation or cav_lane_changes
        self._cav: dict[str, bool] = {}
        self._vtype: dict[str, str] = {}
        self._vclass: dict[str, str] = {}
        self._min_gap: dict[str, float] = {}
        self._lane_centre: dict[str, tuple[float, float]] = {}
        self._route: dict[str, tuple[str, ...]] = {}
        self._lane_length: dict[str, float] = {}
        self._lane_map: RouteLaneMap | None = None
        self._junctions: JunctionMap | None = None
        self._max_lanes = 0
        self.notes: list[str] = []
        """Run notes found while stepping (a CAV route that cannot be followed, once per vehicle)."""
        self._running = False
        self.time_s = scenario.begin_s

    # ------------------------------------------------------------------------------------------ lifecycle
    def command(self, sumocfg: Path | None = None) -> list[str]:
        """The SUMO command line (the binary from sumolib.checkBinary). ``sumocfg``: the configuration to start
        from (default: the scenario's; :meth:`start` passes its headless copy, ``traffic/headless.py``)."""
        import sumolib

        cmd = [sumolib.checkBinary("sumo"), "-c", str(sumocfg or self.scenario.sumocfg)]
        if self.scenario.route_files:
            cmd += ["--route-files", ",".join(str(p) for p in self.scenario.route_files)]
        cmd += ["--seed", str(self.seed), "--step-length", repr(self.step_length_s),
               "--no-step-log", "true", "--no-warnings", "true", "--duration-log.disable", "true",
               "--collision.action", self.collision_action, "--collision.check-junctions", "true",
               "--collision.mingap-factor", "0"]
        if self.lateral_resolution_m:
            cmd += ["--lateral-resolution", repr(self.lateral_resolution_m)]
        if self.car_following:
            cmd += ["--carfollow.model", self.car_following]
        if self.log_file is not None:
            cmd += ["--error-log", str(self.log_file)]
        return cmd + list(self.extra_args)

    def start(self) -> TrafficSnapshot:
        """Start libsumo on the scenario (headless), subscribe to the step events and run the warm-up; the first
        snapshot after it. ScenarioError when SUMO refuses the scenario; one simulation per process."""
        if _ACTIVE:
            raise RuntimeError("libsumo runs one simulation per process; close the running one first")
        ls = _libsumo()
        with headless_config(self.scenario.sumocfg, self.scenario.gui_options) as sumocfg:
            try:
                ls.start(self.command(sumocfg))
            except Exception as exc:  # libsumo raises TraCIException / FatalTraCIError with SUMO's message
                message = " ".join(str(exc).split()) or type(exc).__name__
                raise ScenarioError(f"{self.scenario.sumocfg}: SUMO refused to start: {message}") from None
        _ACTIVE.append(self)
        self._running = True
        c = ls.constants if hasattr(ls, "constants") else ls
        self._vars = [c.VAR_POSITION3D, c.VAR_SPEED, c.VAR_ACCELERATION, c.VAR_ANGLE, c.VAR_LANE_ID,
                      c.VAR_LANE_INDEX, c.VAR_LANEPOSITION_LAT, c.VAR_LENGTH, c.VAR_WIDTH]
        self._cav_vars = self._vars + [c.VAR_ALLOWED_SPEED]
        if self.cav_navigation:
            self._cav_vars += [c.VAR_LANEPOSITION, c.VAR_ROUTE_INDEX]
            self._lane_map = RouteLaneMap(self.scenario.net)
            self._junctions = JunctionMap(self.scenario.net)
            self._max_lanes = max((len(e.getLanes()) for e in self.scenario.net.getEdges()), default=0)
        self._c = c
        ls.simulation.subscribe([c.VAR_DEPARTED_VEHICLES_IDS, c.VAR_ARRIVED_VEHICLES_IDS,
                                 c.VAR_TELEPORT_STARTING_VEHICLES_IDS, c.VAR_TELEPORT_ENDING_VEHICLES_IDS])
        snapshot = self._advance()
        warm_steps = int(round(self.warmup_s / self.step_length_s))
        for _ in range(warm_steps):
            snapshot = self._advance()
        return snapshot

    def close(self) -> None:
        """Close libsumo if this backend runs it (idempotent); another backend may start after."""
        if self._running:
            _libsumo().close()
            self._running = False
            _ACTIVE.remove(self)

    def __enter__(self) -> SumoBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------------ stepping
    def step(self) -> TrafficSnapshot:
        """One SUMO step of Δ (a long-term slot); the new snapshot with the step's events (:class:`TrafficBackend`)."""
        return self._advance()

    def finished(self) -> bool:
        """No vehicle is left or expected (SUMO's minimum expected number is 0)."""
        return _libsumo().simulation.getMinExpectedNumber() <= 0

    def _on_depart(self, departed: Sequence[str]) -> None:
        ls = _libsumo()
        veh = ls.vehicle
        for vid in departed:
            vtype = veh.getTypeID(vid)
            vclass = veh.getVehicleClass(vid)
            cav = self.roles.is_cav(vid, vtype, vclass)
            self._cav[vid] = cav
            self._vtype[vid] = vtype
            self._min_gap[vid] = veh.getMinGap(vid)
            self._vclass[vid] = vclass
            if cav:
                veh.subscribe(vid, self._cav_vars)
                if self.cav_navigation:
                    self._on_cav_route(vid, tuple(veh.getRoute(vid)), vclass)
                veh.subscribeLeader(vid, self.leader_lookahead_m)
                veh.setSpeedMode(vid, self.cav_speed_mode)
                if self.lateral_enabled:
                    veh.setLaneChangeMode(vid, CAV_LANE_CHANGE_MODE if self.cav_lane_changes
                                          else CAV_LANE_CHANGE_MODE_SUMO)
                    veh.setMaxSpeedLat(vid, self.cav_max_speed_lat_mps)
                    veh.setParameter(vid, "laneChangeModel.lcAccelLat", "100")
            else:
                veh.subscribe(vid, self._vars)

    def _advance(self) -> TrafficSnapshot:
        ls = _libsumo()
        c = self._c
        ls.simulationStep()
        self.time_s = ls.simulation.getTime()
        sim = ls.simulation.getSubscriptionResults()
        departed = tuple(sim[c.VAR_DEPARTED_VEHICLES_IDS])
        arrived = tuple(sim[c.VAR_ARRIVED_VEHICLES_IDS])
        self._on_depart(departed)
        for vid in arrived:
            self._cav.pop(vid, None)
            self._vtype.pop(vid, None)
            self._vclass.pop(vid, None)
            self._min_gap.pop(vid, None)
            self._route.pop(vid, None)
        collisions = tuple((col.collider, col.victim, col.type) for col in ls.simulation.getCollisions())
        events = TrafficEvents(departed, arrived, tuple(sim[c.VAR_TELEPORT_STARTING_VEHICLES_IDS]),
                               tuple(sim[c.VAR_TELEPORT_ENDING_VEHICLES_IDS]), collisions)
        return self._snapshot(ls.vehicle.getAllSubscriptionResults(), events)

    def _snapshot(self, results: dict, events: TrafficEvents) -> TrafficSnapshot:
        """The snapshot of the step's subscription results: the scalar variables of all vehicles are read as one
        (V, 7) table (one ``itemgetter`` per vehicle), each column a contiguous array; leaders, followers and
        traffic lights for the CAVs only."""
        c = self._c
        ids_list = list(results)
        rows = list(results.values())
        n = len(rows)
        ids = np.array(ids_list, dtype=object)
        is_cav = np.fromiter(map(self._cav.get, ids_list, repeat(False)), bool, n)
        front = np.array(list(map(itemgetter(c.VAR_POSITION3D), rows)), float).reshape(n, 3)
        scalars = itemgetter(c.VAR_ANGLE, c.VAR_LENGTH, c.VAR_SPEED, c.VAR_ACCELERATION, c.VAR_LANEPOSITION_LAT,
                             c.VAR_WIDTH, c.VAR_LANE_INDEX)
        angle_deg, length, speed, accel, lateral, width, lane_index = (
            np.array(list(map(scalars, rows)), float).reshape(n, 7).T.copy())
        heading = np.radians(90.0 - angle_deg)
        centre = front.copy()
        centre[:, 0] -= 0.5 * length * np.cos(heading)
        centre[:, 1] -= 0.5 * length * np.sin(heading)
        leader_id = np.full(n, "", dtype=object)
        leader_index = np.full(n, -1, np.int64)
        gap = np.full(n, math.inf)
        allowed = np.full(n, math.nan)
        follower_id = np.full(n, "", dtype=object)
        follower_index = np.full(n, -1, np.int64)
        follower_gap = np.full(n, math.inf)
        tls_dist = np.full(n, math.inf)
        tls_state = np.full(n, "", dtype=object)
        veh = _libsumo().vehicle
        row_of = {vid: i for i, vid in enumerate(ids_list)}
        for i in np.flatnonzero(is_cav).tolist():
            r = rows[i]
            vid = ids_list[i]
            lead = r.get(c.VAR_LEADER)
            if lead and lead[0]:
                leader_id[i] = lead[0]
                leader_index[i] = row_of.get(lead[0], -1)
                gap[i] = lead[1] + self._min_gap.get(vid, 0.0)
            allowed[i] = r[c.VAR_ALLOWED_SPEED]
            follower, f_gap = veh.getFollower(vid, self.follower_lookback_m)
            if follower:
                follower_id[i] = follower
                follower_index[i] = row_of.get(follower, -1)
                follower_gap[i] = f_gap + self._min_gap.get(follower, 0.0)
            tls = veh.getNextTLS(vid)
            if tls:
                tls_dist[i] = tls[0][2]
                tls_state[i] = tls[0][3]
        lane_ids = list(map(itemgetter(c.VAR_LANE_ID), rows))
        known = self._lane_centre
        lane_center, lane_width = np.array([known.get(k) or self._lane_geometry(k) for k in lane_ids],
                                           float).reshape(n, 2).T.copy()
        route_lanes, lane_end, junction_link = self._route_lanes(ids_list, rows, is_cav, lane_ids)
        return TrafficSnapshot(
            time_s=self.time_s, ids=ids, is_cav=is_cav,
            vtype=np.array(list(map(self._vtype.get, ids_list, repeat(""))), dtype=object).reshape(n),
            vclass=np.array(list(map(self._vclass.get, ids_list, repeat(""))), dtype=object).reshape(n),
            pos_m=centre, speed_mps=speed, accel_mps2=accel, heading_rad=heading,
            lane_id=np.array(lane_ids, dtype=object).reshape(n), lane_index=lane_index.astype(np.int64),
            lateral_offset_m=lateral, length_m=length, leader_index=leader_index, leader_id=leader_id, gap_m=gap,
            allowed_speed_mps=allowed, width_m=width, lane_center_m=lane_center, lane_width_m=lane_width,
            tls_distance_m=tls_dist, tls_state=tls_state, follower_index=follower_index,
            follower_gap_m=follower_gap, events=events, route_lanes_m=route_lanes,
            lane_end_m=lane_end, junction_link=junction_link, junctions=self._junctions)

    def _on_cav_route(self, vid: str, route: tuple[str, ...], vclass: str) -> None:
        """Keep a departing CAV's route (its own navigation, MODEL 7.4a); a route that cannot be followed (no lane of
        an edge connects to the next route edge) becomes one run note."""
        self._route[vid] = route
        if self._lane_map is not None:
            broken = self._lane_map.broken_at(route, vclass or "passenger")
            if broken >= 0:
                self.notes.append(f"CAV {vid!r}: its route cannot be followed: no lane of edge {route[broken]!r} "
                                  f"connects to {route[broken + 1]!r}; it stops at the lane end")

    def _route_lanes(self, ids_list: list[str], rows: list, is_cav: np.ndarray, lane_ids: list[str]
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``TrafficSnapshot.route_lanes_m`` (V, K), ``lane_end_m`` (V,) and ``junction_link`` (V,) from each CAV's
        route, route index and lane position."""
        c = self._c
        out = np.full((len(ids_list), self._max_lanes), math.nan)
        lane_end = np.full(len(ids_list), math.inf)
        link = np.full(len(ids_list), -1, np.int64)
        lane_map, junctions = self._lane_map, self._junctions
        if lane_map is None:
            return out, lane_end, link
        for i in np.flatnonzero(is_cav).tolist():
            lane = lane_ids[i]
            length = self._lane_length.get(lane)
            if length is None:
                length = self._lane_length[lane] = _libsumo().lane.getLength(lane)
            lane_end[i] = length - rows[i][c.VAR_LANEPOSITION]
            route = self._route.get(ids_list[i])
            if not route or lane.startswith(":"):
                continue
            index = int(rows[i][c.VAR_ROUTE_INDEX])
            if not 0 <= index < len(route) or lane.rpartition("_")[0] != route[index]:
                continue
            cont = lane_map.continuation_m(route, index, self._vclass.get(ids_list[i], "") or "passenger")
            k = min(cont.size, self._max_lanes)
            out[i, :k] = cont[:k] - rows[i][c.VAR_LANEPOSITION]
            if junctions is not None and index + 1 < len(route):
                link[i] = junctions.link(lane, route[index + 1])
        return out, lane_end, link

    def _lane_geometry(self, lane_id: str) -> tuple[float, float]:
        """(lateral coordinate of a lane's centre from the right edge of its edge, lane width), cached per lane."""
        geometry = self._lane_centre.get(lane_id)
        if geometry is None:
            lane = _libsumo().lane
            edge = lane.getEdgeID(lane_id)
            index = int(lane_id.rsplit("_", 1)[1]) if "_" in lane_id else 0
            below = sum(lane.getWidth(f"{edge}_{k}") for k in range(index))
            width = lane.getWidth(lane_id)
            geometry = self._lane_centre[lane_id] = (below + 0.5 * width, width)
        return geometry

    def apply(self, vehicle_ids: Sequence[str], speed_mps: np.ndarray, lateral_shift_m: np.ndarray) -> None:
        """Command the CAVs for the next step: ``setSpeed`` to ``speed_mps`` (n,) [m/s] and, with the sublane
        model, ``changeSublane`` by ``lateral_shift_m`` (n,) [m] where it exceeds 1 µm (MODEL 7.2)."""
        veh = _libsumo().vehicle
        lateral = self.lateral_enabled
        for vid, v, dq in zip(vehicle_ids, np.asarray(speed_mps).tolist(), np.asarray(lateral_shift_m).tolist()):
            veh.setSpeed(vid, v)
            if lateral and abs(dq) > 1e-6:
                veh.changeSublane(vid, dq)
