"""The lanes that follow a route, from the network file (MODEL 7.4a): what a CAV's navigation map tells it.

For a route (its edge ids) and the index of the edge a vehicle is on, :meth:`RouteLaneMap.continuation_m` gives, for
every lane of that edge, how far along the route one can drive from the lane's start without changing lanes: the
lane's length plus the best continuation among the lanes of the next route edge it connects to (the connections of
the network, junction lengths neglected), recursively, up to :data:`LOOKAHEAD_M` (further counts as ∞, and so does
the route's last edge: any of its lanes reaches the arrival). A lane that does not allow the vehicle's class is
−∞ (never a target). It knows the map and the vehicle's own route, nothing about the other vehicles; results are
cached per (route, index, vClass).

A lane of the current edge with the largest continuation is where the vehicle should be; the continuation of its
own lane minus its position on the lane is the distance left to change (``control/lanes.py``). A route edge none of
whose lanes connects to the next route edge cannot be followed (:meth:`RouteLaneMap.broken_at`).
"""

from __future__ import annotations

import math

import numpy as np

LOOKAHEAD_M = 1000.0
"""Continuations beyond this distance are all as good (∞) [m]."""


class RouteLaneMap:
    """Route-following lane continuations of a sumolib network (module docstring)."""

    def __init__(self, net) -> None:
        self.net = net
        self._cache: dict[tuple[tuple[str, ...], int, str], np.ndarray] = {}
        self._lanes: dict[str, list] = {}

    def _edge_lanes(self, edge_id: str) -> list:
        lanes = self._lanes.get(edge_id)
        if lanes is None:
            lanes = self._lanes[edge_id] = list(self.net.getEdge(edge_id).getLanes()) if self.net.hasEdge(edge_id) \
                else []
        return lanes

    def n_lanes(self, edge_id: str) -> int:
        """Number of lanes of an edge (0 for an unknown edge, e.g. an internal one)."""
        return len(self._edge_lanes(edge_id))

    def continuation_m(self, route: tuple[str, ...], index: int, vclass: str = "passenger") -> np.ndarray:
        """(L,) for the L lanes of ``route[index]`` (by lane index): the distance along the route drivable from each
        lane's start without a lane change [m] (∞ beyond :data:`LOOKAHEAD_M` or to the route's end, −∞ where the
        class is not allowed). Empty for an index outside the route or an unknown edge."""
        key = (route, index, vclass)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        if not 0 <= index < len(route) or not self._edge_lanes(route[index]):
            out = np.zeros(0)
        else:
            out = self._compute(route, index, vclass)
        self._cache[key] = out
        return out

    def _compute(self, route: tuple[str, ...], index: int, vclass: str) -> np.ndarray:
        # walk forward until the lookahead is covered, then fill continuations backward
        last = index
        covered = 0.0
        while last < len(route) - 1 and covered < LOOKAHEAD_M and self._edge_lanes(route[last + 1]):
            covered += self._edge_lanes(route[last])[0].getLength()
            last += 1
        reaches_end = last == len(route) - 1
        lanes = self._edge_lanes(route[last])
        cont = {lane.getID(): (math.inf if reaches_end or covered >= LOOKAHEAD_M else lane.getLength())
                if _allows(lane, vclass) else -math.inf for lane in lanes}
        for i in range(last - 1, index - 1, -1):
            nxt = route[i + 1]
            new = {}
            for lane in self._edge_lanes(route[i]):
                if not _allows(lane, vclass):
                    new[lane.getID()] = -math.inf
                    continue
                best = -math.inf
                for conn in lane.getOutgoing():
                    to = conn.getToLane()
                    if to.getEdge().getID() == nxt:
                        best = max(best, cont.get(to.getID(), -math.inf))
                new[lane.getID()] = lane.getLength() + max(best, 0.0)
            cont = new
        return np.array([cont[lane.getID()] for lane in self._edge_lanes(route[index])], float)

    def broken_at(self, route: tuple[str, ...], vclass: str = "passenger") -> int:
        """The first index i of the route whose edge has no lane (of the class) connecting to route[i + 1]; −1 if the
        whole route can be followed."""
        for i in range(len(route) - 1):
            lanes = self._edge_lanes(route[i])
            if not lanes or not self._edge_lanes(route[i + 1]):
                continue
            ok = any(_allows(lane, vclass) and any(c.getToLane().getEdge().getID() == route[i + 1]
                                                   for c in lane.getOutgoing()) for lane in lanes)
            if not ok:
                return i
        return -1


def _allows(lane, vclass: str) -> bool:
    try:
        return bool(lane.allows(vclass))
    except Exception:  # an unknown class name: sumolib raises; treat as allowed
        return True
