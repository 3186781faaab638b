"""Classify every collision of a run by who was at fault (issue 21, MODEL 7.4a / 7.5).

Usage: ``python scripts/classify_collisions.py RUN_DIR [RUN_DIR ...] [--net NET] [--json]``

Reads the collision lines of the run's ``sumo.log`` (SUMO names the collider, the victim, the lane, the type and the
time), the vehicles' roles, lanes and lateral offsets from the run's recording (``run.mcap``: ``/vehicles/registry``,
``/traffic/lanes``, ``/traffic/vehicles``) and the junctions' right of way from the network file (the request
matrix of each junction, ``<request response=... foes=...>``, through sumolib; the network is the one named by the
run's ``manifest.json`` unless ``--net`` is given). A pair reported on consecutive steps is one collision.

Classes (the vehicle at fault in brackets):

* ``junction``: a SUMO junction collision. Each vehicle's link is the connection from the last normal lane it was on
  before the collision to the first one after it. The vehicle whose link had to yield to the other's (the other's
  link prohibits it) is at fault; where neither or both prohibit (equal-rank links, a merge into one lane) the
  collider (the one that ran into the other) is; a link that cannot be found gives ``unclear``.
* ``rear_end``: SUMO's ``collision`` on a lane: the collider ran into the vehicle ahead, and is at fault, unless the
  victim was changing lanes (its lane changed within :data:`CHANGE_WINDOW_S` before, or its lateral offset exceeded
  :data:`CHANGING_OFFSET_M`) and the collider was not: then the victim cut in (``lane_change``).
* ``lateral``: any other collision (SUMO's side / swap types): the vehicle that was changing lanes is at fault (the
  one with the larger lateral offset where both or neither were).

The class of a collision with a CAV at fault is prefixed ``cav_`` (``cav_rear_end``: the CAV ran into the vehicle
ahead; ``cav_lane_change``: it changed lanes into another; ``cav_junction``: it did not yield), otherwise ``hdv_``.
The output lists every collision and the counts per class.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import Counter
from pathlib import Path

COLLISION_LINE = re.compile(r"Vehicle '(?P<collider>[^']+)'; (?P<kind>[\w ]*?)collision with (?:vehicle|person) "
                            r"'(?P<victim>[^']+)', lane='(?P<lane>[^']*)'.*?time=(?P<time>[\d.]+)")
CHANGE_WINDOW_S = 1.0
"""A lane index change within this time before a collision marks the vehicle as changing lanes [s]."""
CHANGING_OFFSET_M = 0.8
"""A lateral offset from the lane centre above this marks a vehicle as changing lanes [m]."""
REPEAT_S = 1.0
"""Reports of one pair within this time of the previous report are the same collision [s]."""


def read_collisions(log_text: str) -> list[dict]:
    """The collision reports of a ``sumo.log`` [{collider, victim, kind, lane, time_s}], one per collision."""
    out: list[dict] = []
    last: dict[frozenset, float] = {}
    for m in COLLISION_LINE.finditer(log_text):
        t = float(m["time"])
        pair = frozenset((m["collider"], m["victim"]))
        seen = last.get(pair)
        last[pair] = t
        if seen is not None and t - seen <= REPEAT_S:
            continue
        kind = m["kind"].strip() or "collision"
        out.append({"collider": m["collider"], "victim": m["victim"], "kind": kind, "lane": m["lane"], "time_s": t})
    return out


class Tracks:
    """Per vehicle id: times (T,), lane ids, lateral offsets, and its role, from a run's recording."""

    def __init__(self, run_dir: Path) -> None:
        from isac_cosim.recording.reader import RunLog

        log = RunLog(run_dir)
        self.role: dict[str, str] = {}
        self.id_of: dict[int, str] = {}
        for _, m in log.messages("/vehicles/registry"):
            for index, vid, role in zip(m["index"], m["sumo_id"], m["role"]):
                self.id_of[int(index)] = vid
                if role != "?" or vid not in self.role:
                    self.role[vid] = role
        lanes: dict[int, str] = {}
        for _, m in log.messages("/traffic/lanes"):
            lanes.update(zip(m["index"], m["lane_id"]))
        self.rows: dict[str, list[tuple[float, str, float]]] = {}
        for t, m in log.messages("/traffic/vehicles"):
            for index, lane, q in zip(m.index, m.lane, m.lateral_offset_m):
                vid = self.id_of.get(int(index))
                if vid is not None:
                    self.rows.setdefault(vid, []).append((float(t), lanes.get(int(lane), ""), float(q)))

    def at(self, vid: str, t: float) -> tuple[str, float] | None:
        """(lane, lateral offset) of the last record at or before ``t``."""
        best = None
        for tt, lane, q in self.rows.get(vid, []):
            if tt > t + 1e-6:
                break
            best = (lane, q)
        return best

    def changing(self, vid: str, t: float) -> tuple[bool, float]:
        """Whether the vehicle was changing lanes at ``t`` (module docstring) and its |lateral offset|."""
        recs = [(tt, lane, q) for tt, lane, q in self.rows.get(vid, []) if t - CHANGE_WINDOW_S - 1e-6 <= tt <= t + 1e-6]
        if not recs:
            return False, 0.0
        normal = [lane for _, lane, _ in recs if lane and not lane.startswith(":")]
        lane_changed = len({lane.rpartition("_")[0] for lane in normal}) == 1 and len(set(normal)) > 1
        q = abs(recs[-1][2])
        return lane_changed or q > CHANGING_OFFSET_M, q

    def link(self, vid: str, t: float) -> tuple[str, str] | None:
        """(last normal lane before t, first normal lane after t): the connection it crossed the junction on."""
        before = after = None
        for tt, lane, _ in self.rows.get(vid, []):
            if not lane or lane.startswith(":"):
                continue
            if tt <= t + 1e-6:
                before = lane
            elif after is None:
                after = lane
                break
        return (before, after) if before and after else None


class RightOfWay:
    """Link indices and the prohibits relation of a network's junctions (sumolib, the request matrices)."""

    def __init__(self, net_file: Path) -> None:
        import sumolib

        self.net = sumolib.net.readNet(str(net_file), withInternal=False)
        self.via: dict[str, tuple[object, int]] = {}
        for edge in self.net.getEdges():
            for lane in edge.getLanes():
                for conn in lane.getOutgoing():
                    if conn.getViaLaneID():
                        self.via[conn.getViaLaneID()] = (conn.getFrom().getToNode(), int(conn.getJunctionIndex()))

    def link_of(self, lanes: tuple[str, str] | None, internal: str) -> tuple[object, int] | None:
        """The link of a vehicle: from its lanes before and after the junction, else from the junction lane it was
        on (the first internal lane of a connection)."""
        return (self.links(lanes) if lanes else None) or self.via.get(internal)

    def links(self, lanes: tuple[str, str]) -> tuple[object, int] | None:
        """(node, junction link index) of the connection from lane ``lanes[0]`` to lane ``lanes[1]``."""
        try:
            frm = self.net.getLane(lanes[0])
        except Exception:
            return None
        for conn in frm.getOutgoing():
            if conn.getToLane().getID() == lanes[1]:
                return conn.getFrom().getToNode(), int(conn.getJunctionIndex())
        return None

    @staticmethod
    def prohibits(node, prohibitor: int, prohibited: int) -> bool:
        """Whether link ``prohibitor`` has the right of way over link ``prohibited`` of ``node``."""
        row = node._prohibits.get(prohibited)
        return bool(row) and 0 <= prohibitor < len(row) and row[-(prohibitor + 1)] == "1"


def classify(event: dict, tracks: Tracks, row: RightOfWay | None) -> dict:
    """The event with ``roles``, ``fault`` (the id at fault or None), ``reason`` and ``cls`` (module docstring)."""
    a, b, t = event["collider"], event["victim"], event["time_s"]
    out = dict(event, collider_role=tracks.role.get(a, "?"), victim_role=tracks.role.get(b, "?"))
    fault, reason = None, ""
    if event["kind"] == "junction":
        la, lb = tracks.link(a, t), tracks.link(b, t)
        lane_b = (tracks.at(b, t) or ("", 0.0))[0]
        ka = row.link_of(la, event["lane"]) if row else None
        kb = row.link_of(lb, lane_b) if row else None
        out["links"] = [la, lb]
        if ka and kb and ka[0] is kb[0]:
            a_yields = RightOfWay.prohibits(ka[0], kb[1], ka[1])
            b_yields = RightOfWay.prohibits(ka[0], ka[1], kb[1])
            if a_yields and not b_yields:
                fault, reason = a, "collider's link yields to the victim's"
            elif b_yields and not a_yields:
                fault, reason = b, "victim's link yields to the collider's"
            else:
                fault, reason = a, "equal-rank links: the collider ran into the other"
        else:
            reason = "links not found"
        cls = "junction"
    else:
        ca, qa = tracks.changing(a, t)
        cb, qb = tracks.changing(b, t)
        if event["kind"] == "collision":
            if cb and not ca:
                fault, cls, reason = b, "lane_change", "the victim cut in front of the collider"
            else:
                fault, cls, reason = a, "rear_end", "the collider ran into the vehicle ahead"
        else:
            fault = a if (ca and not cb) or (ca == cb and qa >= qb) else b
            cls, reason = "lane_change", "the vehicle changing lanes"
    role = tracks.role.get(fault, "?") if fault is not None else None
    out.update(fault=fault, fault_role=role, reason=reason,
               cls="unclear" if fault is None else ("cav_" if role == "CAV" else "hdv_") + cls)
    return out


def run_net(run_dir: Path) -> Path | None:
    """The network file of a run (from its manifest's sumocfg), or None."""
    man = run_dir / "manifest.json"
    if not man.exists():
        return None
    text = man.read_text()
    for m in re.finditer(r'"([^"]+\.sumocfg)"', text):
        cfg = Path(m[1])
        if cfg.exists():
            net = re.search(r'<net-file value="([^"]+)"', cfg.read_text())
            if net:
                return (cfg.parent / net[1]).resolve()
    return None


def classify_run(run_dir: Path, net: Path | None = None) -> dict:
    """{"collisions": [classified events], "counts": {cls: n}, "cav_at_fault": n} of one run directory."""
    log = run_dir / "sumo.log"
    events = read_collisions(log.read_text() if log.exists() else "")
    if not events:
        return {"run": str(run_dir), "collisions": [], "counts": {}, "cav_at_fault": 0}
    tracks = Tracks(run_dir)
    net = net or run_net(run_dir)
    row = RightOfWay(net) if net else None
    done = [classify(e, tracks, row) for e in events]
    counts = Counter(e["cls"] for e in done)
    return {"run": str(run_dir), "collisions": done, "counts": dict(counts),
            "cav_at_fault": sum(v for k, v in counts.items() if k.startswith("cav_"))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--net", type=Path, default=None, help="the network file (default: from the run's manifest)")
    ap.add_argument("--json", action="store_true", help="print one JSON object per run")
    args = ap.parse_args(argv)
    for run in args.runs:
        res = classify_run(run, args.net)
        if args.json:
            print(json.dumps(res))
            continue
        print(f"{run}: {len(res['collisions'])} collisions, {res['cav_at_fault']} with a CAV at fault, "
              f"{res['counts']}")
        for e in res["collisions"]:
            print(f"  t={e['time_s']:.1f} {e['kind']:<9} {e['collider']}({e['collider_role']}) -> "
                  f"{e['victim']}({e['victim_role']}) lane={e['lane']}: {e['cls']} ({e['reason']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
