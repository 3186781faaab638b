"""A SUMO-free traffic backend with the same interface as ``sumo.py``, for fast tests (STYLE 7).

N vehicles drive along +x on straight parallel lanes (lane i centred at y = i·lane_width). Each vehicle departs
at its ``depart_s`` and arrives when its front passes ``road_m``. HDVs follow a scripted speed profile if given,
else a simple car-following law (Krauss-like: the safe speed for the gap, capped by the desired speed and by
accel/decel limits). CAVs do exactly what :meth:`FakeBackend.apply` tells them (speed and lateral shift), so
tests can script every quantity and compare metrics with hand-computed values. Position update is Euler, as in
SUMO's default.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from isac_cosim.traffic.roles import DEFAULT_VCLASS, is_road_vehicle
from isac_cosim.traffic.snapshot import TrafficEvents, TrafficSnapshot


@dataclass
class FakeVehicle:
    """One scripted vehicle. ``speed_profile(t_s)`` (optional) overrides an HDV's car following."""

    vehicle_id: str
    is_cav: bool
    depart_s: float = 0.0
    lane: int = 0
    x_m: float = 0.0
    speed_mps: float = 10.0
    length_m: float = 4.5
    width_m: float = 1.8
    desired_speed_mps: float = 13.89
    speed_profile: Callable[[float], float] | None = None
    lateral_speed_profile: Callable[[float], float] | None = None
    """An HDV's lateral speed [m/s] (left positive) over time (optional): it drifts across lanes, changing lane
    when its centre crosses a lane border (a scripted cut-in)."""
    vclass: str = DEFAULT_VCLASS
    """SUMO vClass; one that is not a road vehicle (``traffic/roles.py``) makes it other traffic, never a CAV."""

    def __post_init__(self) -> None:
        if self.is_cav and not is_road_vehicle(self.vclass):
            raise ValueError(f"fake vehicle {self.vehicle_id!r}: a CAV must be a road vehicle, got vClass "
                             f"{self.vclass!r}")


class FakeBackend:
    """TrafficBackend over straight lanes; see the module docstring."""

    lateral_enabled = True

    def __init__(self, vehicles: Sequence[FakeVehicle], *, step_length_s: float = 0.1, n_lanes: int = 2,
                 lane_width_m: float = 4.0, road_m: float = 1000.0, accel_mps2: float = 2.6,
                 decel_mps2: float = 4.5, tau_s: float = 1.0, min_gap_m: float = 2.5):
        self.step_length_s = step_length_s
        self.n_lanes = n_lanes
        self.lane_width_m = lane_width_m
        self.road_m = road_m
        self.accel_mps2, self.decel_mps2, self.tau_s, self.min_gap_m = accel_mps2, decel_mps2, tau_s, min_gap_m
        self._pending = sorted(vehicles, key=lambda v: v.depart_s)
        self._active: dict[str, dict] = {}
        self._commands: dict[str, tuple[float, float]] = {}
        self.time_s = 0.0

    def start(self) -> TrafficSnapshot:
        """Depart the vehicles due at t = 0 and return the first snapshot (no warm-up)."""
        return self._advance(first=True)

    def close(self) -> None:
        """Drop the vehicles in the network."""
        self._active.clear()

    def finished(self) -> bool:
        """No vehicle is left or waiting to depart."""
        return not self._pending and not self._active

    def apply(self, vehicle_ids: Sequence[str], speed_mps: np.ndarray, lateral_shift_m: np.ndarray) -> None:
        """Hold each active CAV's target speed (n,) [m/s] and lateral shift (n,) [m] for the next step."""
        for vid, v, dq in zip(vehicle_ids, np.asarray(speed_mps).tolist(), np.asarray(lateral_shift_m).tolist()):
            if vid in self._active:
                self._commands[vid] = (v, dq)

    def step(self) -> TrafficSnapshot:
        """Advance Δ: commanded CAVs as told, HDVs by their profile or the Krauss-like law; the new snapshot."""
        return self._advance(first=False)

    def _followers(self) -> dict[str, tuple[str, float]]:
        return {front: (back, gap) for back, (front, gap) in self._leaders().items()}

    def _leaders(self) -> dict[str, tuple[str, float]]:
        out: dict[str, tuple[str, float]] = {}
        by_lane: dict[int, list[dict]] = {}
        for st in self._active.values():
            by_lane.setdefault(st["lane"], []).append(st)
        for lane_vehicles in by_lane.values():
            lane_vehicles.sort(key=lambda s: s["x"])
            for back, front in zip(lane_vehicles[:-1], lane_vehicles[1:]):
                out[back["id"]] = (front["id"], front["x"] - front["length"] - back["x"])
        return out

    def _advance(self, first: bool) -> TrafficSnapshot:
        dt = self.step_length_s
        departed: list[str] = []
        arrived: list[str] = []
        accel: dict[str, float] = {}
        if not first:
            self.time_s = round(self.time_s + dt, 9)
            leaders = self._leaders()
            for vid, st in list(self._active.items()):
                v_old = st["speed"]
                if st["cav"] and vid in self._commands:
                    v_new, dq = self._commands.pop(vid)
                    st["lat"] += dq
                elif st["profile"] is not None:
                    v_new = float(st["profile"](self.time_s))
                    self._drift(st, dt)
                else:
                    v_new = min(st["desired"], v_old + self.accel_mps2 * dt)
                    if vid in leaders:
                        lid, gap = leaders[vid]
                        v_l = self._active[lid]["speed"]
                        v_safe = v_l + (gap - self.min_gap_m - v_l * self.tau_s) / (
                            (v_old + v_l) / (2 * self.decel_mps2) + self.tau_s)
                        v_new = min(v_new, max(v_safe, 0.0))
                    v_new = max(v_new, v_old - self.decel_mps2 * dt, 0.0)
                    self._drift(st, dt)
                st["speed"] = max(v_new, 0.0)
                accel[vid] = (st["speed"] - v_old) / dt
                st["x"] += st["speed"] * dt
                if st["x"] > self.road_m:
                    arrived.append(vid)
            for vid in arrived:
                del self._active[vid]
        while self._pending and self._pending[0].depart_s <= self.time_s + 1e-9:
            fv = self._pending.pop(0)
            self._active[fv.vehicle_id] = dict(
                id=fv.vehicle_id, cav=fv.is_cav, lane=fv.lane, x=fv.x_m + fv.length_m, lat=0.0,
                speed=fv.speed_mps, length=fv.length_m, width=fv.width_m, desired=fv.desired_speed_mps,
                profile=fv.speed_profile, lateral=fv.lateral_speed_profile, vclass=fv.vclass)
            departed.append(fv.vehicle_id)
        return self._snapshot(TrafficEvents(tuple(departed), tuple(arrived)), accel)

    def _drift(self, st: dict, dt: float) -> None:
        """An HDV's scripted lateral motion; the lane follows its centre."""
        if st["lateral"] is None:
            return
        st["lat"] += float(st["lateral"](self.time_s)) * dt
        half = 0.5 * self.lane_width_m
        while st["lat"] > half and st["lane"] < self.n_lanes - 1:
            st["lane"] += 1
            st["lat"] -= self.lane_width_m
        while st["lat"] < -half and st["lane"] > 0:
            st["lane"] -= 1
            st["lat"] += self.lane_width_m

    def _snapshot(self, events: TrafficEvents, accel: dict[str, float]) -> TrafficSnapshot:
        states = list(self._active.values())
        n = len(states)
        ids = np.array([s["id"] for s in states], dtype=object)
        leaders = self._leaders()
        followers = self._followers()
        leader_id = np.array([leaders.get(s["id"], ("", math.inf))[0] for s in states], dtype=object)
        gap = np.array([leaders.get(s["id"], ("", math.inf))[1] for s in states], float)
        lookup = {vid: i for i, vid in enumerate(ids.tolist())}
        length = np.array([s["length"] for s in states], float)
        pos = np.zeros((n, 3))
        pos[:, 0] = [s["x"] for s in states]
        pos[:, 0] -= 0.5 * length
        pos[:, 1] = [s["lane"] * self.lane_width_m + s["lat"] for s in states]
        return TrafficSnapshot(
            time_s=self.time_s, ids=ids, is_cav=np.array([s["cav"] for s in states], bool),
            vtype=np.array(["cav" if s["cav"] else "hdv" for s in states], dtype=object), pos_m=pos,
            speed_mps=np.array([s["speed"] for s in states], float),
            accel_mps2=np.array([accel.get(s["id"], 0.0) for s in states], float),
            heading_rad=np.zeros(n), lane_id=np.array([f"road_{s['lane']}" for s in states], dtype=object),
            lane_index=np.array([s["lane"] for s in states], np.int64),
            lateral_offset_m=np.array([s["lat"] for s in states], float), length_m=length,
            leader_index=np.array([lookup.get(lead, -1) for lead in leader_id.tolist()], np.int64), leader_id=leader_id,
            gap_m=gap, allowed_speed_mps=np.array([s["desired"] for s in states], float),
            width_m=np.array([s["width"] for s in states], float),
            lane_center_m=(np.array([s["lane"] for s in states], float) + 0.5) * self.lane_width_m,
            lane_width_m=np.full(n, self.lane_width_m),
            tls_distance_m=np.full(n, math.inf), tls_state=np.full(n, "", dtype=object),
            follower_index=np.array([lookup.get(followers.get(s["id"], ("", 0.0))[0], -1) for s in states], np.int64),
            follower_gap_m=np.array([followers.get(s["id"], ("", math.inf))[1] for s in states], float),
            events=events, vclass=np.array([s["vclass"] for s in states], dtype=object))
