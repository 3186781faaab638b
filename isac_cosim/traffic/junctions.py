"""The right of way at unsignalised junctions, from the network file (MODEL 7.4b): what a CAV's map tells it.

Every connection (link) of a junction without a traffic light gets an index ℓ. A link *yields* where another link
of its junction has the right of way over it: the junction's request matrix (``<request index=i response=...
foes=...>`` in the network file, read through sumolib): bit j of link i's response is set iff link j prohibits link
i, bit j of its foes iff the two links conflict. For each link the table holds its foes: the distinct incoming lanes
of the links that conflict with it, each by its stop line (the lane's end point), the unit direction of its last
segment, its length and width, whether one of those links has the right of way over this one (``foe_prior``: a
vehicle approaching there is yielded to; otherwise only one already inside the junction is) and whether the
relation is mutual (this link prohibits that foe too: equal rank, first come first served). Links at traffic lights
are left out (the signal rules them, MODEL 7.2).

Arrays (L links, F the most foe lanes of any link; padded, ``foe_valid`` marks the real ones): ``yields`` (L,) bool,
``has_foes`` (L,) bool, ``cross_m`` (L,) the link's length across the junction (its internal lane where the network
was read with them, else the straight line from the incoming lane's end to the outgoing lane's start) [m];
``foe_end_xy_m`` (L, F, 2) [m], ``foe_dir`` (L, F, 2), ``foe_length_m`` (L, F) [m], ``foe_width_m`` (L, F) [m],
``foe_prior``, ``foe_mutual``, ``foe_valid`` (L, F) bool. :meth:`JunctionMap.link` finds the link from a lane to
the next edge of a route. The table knows the map only, nothing about the vehicles.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class FoeLane(NamedTuple):
    """One foe lane of a link: its stop line ``end_xy_m`` (x, y) [m], the unit direction ``direction`` of its last
    segment, ``length_m``, ``width_m``, ``prior`` (a link from it has the right of way over this one) and
    ``mutual`` (module docstring)."""

    end_xy_m: tuple[float, float]
    direction: tuple[float, float]
    length_m: float
    width_m: float
    prior: bool
    mutual: bool


class JunctionMap:
    """Right-of-way tables of a sumolib network's unsignalised junctions (module docstring)."""

    def __init__(self, net) -> None:
        rows: list[tuple[tuple[str, str], float, list[FoeLane]]] = []
        seen: set[tuple[str, str]] = set()
        for node in net.getNodes():
            if "traffic_light" in str(node.getType()) or not getattr(node, "_prohibits", None):
                continue
            conns = _node_links(node)
            prohibits = node._prohibits
            foes_of = getattr(node, "_foes", {})
            n_links = len(conns)
            for i, conn in enumerate(conns):
                if conn.getTLSID():
                    continue
                key = (conn.getFromLane().getID(), conn.getTo().getID())
                if key in seen:
                    continue
                seen.add(key)
                row = prohibits.get(i, "")
                conflicts = foes_of.get(i, "")
                foe_lanes: dict[str, tuple[bool, bool]] = {}
                for j in range(n_links):
                    prior = _bit(row, j)
                    if j == i or not (prior or _bit(conflicts, j)):
                        continue
                    lane_id = conns[j].getFromLane().getID()
                    mutual = prior and _bit(prohibits.get(j, ""), i)
                    was = foe_lanes.get(lane_id, (False, False))
                    foe_lanes[lane_id] = (was[0] or prior, was[1] or mutual)
                foe_rows = []
                for lane_id, (prior, mutual) in foe_lanes.items():
                    lane = net.getLane(lane_id)
                    shape = lane.getShape()
                    (x0, y0), (x1, y1) = shape[-2][:2], shape[-1][:2]
                    seg = math.hypot(x1 - x0, y1 - y0) or 1.0
                    foe_rows.append(FoeLane((x1, y1), ((x1 - x0) / seg, (y1 - y0) / seg), lane.getLength(),
                                            lane.getWidth(), prior, mutual))
                rows.append((key, _cross_length(net, conn), foe_rows))
        self._pack(rows)

    @classmethod
    def from_links(cls, rows: list[tuple[tuple[str, str], float, list[FoeLane]]]) -> JunctionMap:
        """A table from explicit links: [((lane id, next edge id), length across [m], [FoeLane])] (hand-made scenes,
        backends without a sumolib network)."""
        out = cls.__new__(cls)
        out._pack(rows)
        return out

    def _pack(self, rows: list[tuple[tuple[str, str], float, list[FoeLane]]]) -> None:
        self._link = {key: i for i, (key, _, _) in enumerate(rows)}
        cross = [c for _, c, _ in rows]
        foes = [f for _, _, f in rows]
        yields = [any(r.prior for r in f) for f in foes]
        n = len(yields)
        f = max((len(x) for x in foes), default=0)
        self.yields = np.array(yields, bool)
        self.has_foes = np.array([bool(x) for x in foes], bool)
        self.cross_m = np.array(cross, float)
        self.foe_end_xy_m = np.zeros((n, f, 2))
        self.foe_dir = np.zeros((n, f, 2))
        self.foe_length_m = np.zeros((n, f))
        self.foe_width_m = np.zeros((n, f))
        self.foe_prior = np.zeros((n, f), bool)
        self.foe_mutual = np.zeros((n, f), bool)
        self.foe_valid = np.zeros((n, f), bool)
        for ell, foe_rows in enumerate(foes):
            for k, (end, direction, length, width, prior, mutual) in enumerate(foe_rows):
                self.foe_end_xy_m[ell, k] = end
                self.foe_dir[ell, k] = direction
                self.foe_length_m[ell, k] = length
                self.foe_width_m[ell, k] = width
                self.foe_prior[ell, k] = prior
                self.foe_mutual[ell, k] = mutual
                self.foe_valid[ell, k] = True

    _ARRAYS = ("yields", "has_foes", "cross_m", "foe_end_xy_m", "foe_dir", "foe_length_m", "foe_width_m", "foe_prior",
               "foe_mutual", "foe_valid")

    def __eq__(self, other: object) -> bool:
        """Equal tables (the same network read twice gives equal ones)."""
        if not isinstance(other, JunctionMap):
            return NotImplemented
        return self._link == other._link and all(np.array_equal(getattr(self, k), getattr(other, k))
                                                 for k in self._ARRAYS)

    __hash__ = None  # type: ignore[assignment]  # mutable arrays: not hashable

    @property
    def n_links(self) -> int:
        """L, the number of links in the table."""
        return int(self.yields.size)

    def link(self, lane_id: str, next_edge_id: str) -> int:
        """The index of the link from lane ``lane_id`` to edge ``next_edge_id`` (−1: none, or at a signal)."""
        return self._link.get((lane_id, next_edge_id), -1)


def _bit(row: str, j: int) -> bool:
    """Bit j of a request-matrix row (written with link 0 rightmost)."""
    return 0 <= j < len(row) and row[-(j + 1)] == "1"


def _node_links(node) -> list:
    """The node's connections by link index (the order of sumolib's ``Node.getLinkIndex``, computed once)."""
    out = []
    incoming = {e.getID(): e for e in node.getIncoming()}
    for lane_id in getattr(node, "_incLanes", []):
        edge_id, _, index = lane_id.rpartition("_")
        edge = incoming.get(edge_id)
        if edge is None or not index.isdigit():
            continue
        for conn in edge.getLane(int(index)).getOutgoing():
            frm = conn.getFromLane().getEdge().getFunction()
            to = conn.getToLane().getEdge().getFunction()
            if to == "walkingarea" or (frm == "walkingarea" and to != "crossing"):
                continue
            out.append(conn)
    return out


def _cross_length(net, conn) -> float:
    """Length of a link across its junction [m] (module docstring)."""
    via = conn.getViaLaneID()
    if via:
        try:
            return float(net.getLane(via).getLength())
        except Exception:  # a network read without internal lanes
            pass
    a = conn.getFromLane().getShape()[-1]
    b = conn.getToLane().getShape()[0]
    return float(math.hypot(b[0] - a[0], b[1] - a[1]))
