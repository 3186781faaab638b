"""A Foxglove / Lichtblick view of a run, built offline from its log (``isac-cosim log foxglove``; issue 5).

The analysis log stays lean (columnar messages); this converter writes a separate *view* file with the official
Foxglove schemas (``foxglove_schemas_protobuf``), which the 3D, Plot and Raw Messages panels understand:

* ``/tf`` (foxglove.FrameTransform): a static ``world`` → ``map`` transform (identity; map = SUMO network
  coordinates, in metres), published once;
* ``/scene/rsus`` (foxglove.SceneUpdate): every RSU as a mast (cylinder) with a label, published once and kept;
* ``/scene/vehicles`` (foxglove.SceneUpdate): every vehicle as a box, blue for CAVs and grey for HDVs, turned
  to its heading, with an arrow on the roof; hovering shows its SUMO id, role, speed and lane;
* ``/scene/beams`` (foxglove.SceneUpdate): per RSU, a line to every vehicle it beams toward in the first
  recorded short-term slot of the long-term slot, coloured by the vehicle's mean SINR (red −10 dB → yellow →
  green ≥ 30 dB; grey: sensing-only, no SINR) — needs a log recorded with ``--record-radio served`` or ``all``;
* ``/metrics`` (JSON): flat numbers per long-term slot for the Plot panel (TTC, risk, errors, deliveries,
  rates, SINR, sensing).

``rate_hz`` decimates the scene topics (default 10 Hz, i.e. every long-term slot at Δ = 0.1 s); ``/metrics``
keeps every long-term slot. Each vehicle frame starts with a ``SceneEntityDeletion(ALL)`` so vehicles that left
disappear.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.schema import build_file_descriptor_set

from isac_cosim.jsonio import json_text
from isac_cosim.recording.jsontext import json_values
from isac_cosim.recording.mcapfile import McapFile
from isac_cosim.recording.reader import LogError, RunLog

WORLD_FRAME = "world"
MAP_FRAME = "map"
VEHICLE_WIDTH_M = 1.8
VEHICLE_HEIGHT_M = 1.5
MAST_DIAMETER_M = 0.6
BEAM_THICKNESS_M = 0.25
SINR_RED_DB = -10.0
SINR_GREEN_DB = 30.0
CAV_RGBA = (0.12, 0.47, 0.91, 1.0)
HDV_RGBA = (0.62, 0.62, 0.62, 1.0)
RSU_RGBA = (0.95, 0.55, 0.1, 1.0)
NO_SINR_RGBA = (0.7, 0.7, 0.7, 0.6)
SCENE_TOPICS = ("/tf", "/scene/rsus", "/scene/vehicles", "/scene/beams")


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)


def _color(rgba: tuple[float, float, float, float]) -> Color:
    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _yaw(psi: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(psi / 2.0), w=math.cos(psi / 2.0))


def sinr_rgba(sinr_db: float) -> tuple[float, float, float, float]:
    """Red at SINR_RED_DB, yellow half-way, green at SINR_GREEN_DB; grey where unknown (NaN)."""
    if not math.isfinite(sinr_db):
        return NO_SINR_RGBA
    f = min(max((sinr_db - SINR_RED_DB) / (SINR_GREEN_DB - SINR_RED_DB), 0.0), 1.0)
    return (min(1.0, 2.0 * (1.0 - f)), min(1.0, 2.0 * f), 0.1, 1.0)


def to_foxglove(source: str | Path, output: str | Path, rate_hz: float = 10.0) -> dict:
    """Write the view of the log at ``source`` to ``output`` (see the module docstring); returns counts."""
    if not rate_hz > 0:
        raise LogError(f"--rate: expected a positive number of frames per second, got {rate_hz}")
    log = RunLog(source)
    if "/traffic/vehicles" not in log.channels:
        raise LogError(f"{log.path}: the log has no /traffic/vehicles channel")
    registry = _registry(log)
    lanes = _lanes(log)
    manifest = log.metadata.get("manifest", {})
    rsus = [(str(r.get("id", f"rsu_{i}")), np.asarray(r.get("pos_m", (0, 0, 0)), float))
            for i, r in enumerate(manifest.get("rsus", []))]
    metrics = _slot_metrics(log, [r[0] for r in rsus])
    out = Path(output)
    w = McapFile(out, part_path=out.with_name(f".{out.name}.writing"))
    counts = {t: 0 for t in (*SCENE_TOPICS, "/metrics")}
    try:
        scene_sid = w.schema("foxglove.SceneUpdate", "protobuf",
                             build_file_descriptor_set(SceneUpdate).SerializeToString())
        tf_sid = w.schema("foxglove.FrameTransform", "protobuf",
                          build_file_descriptor_set(FrameTransform).SerializeToString())
        keys = sorted({k for m in metrics.values() for k in m})
        metric_schema = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "isac_cosim.view.Metrics",
                         "description": "Flat per-long-term-slot metrics for the Plot panel (null = undefined).",
                         "type": "object",
                         "properties": {k: {"type": ["number", "null"]} for k in keys}}
        met_sid = w.schema("isac_cosim.view.Metrics", "jsonschema", json.dumps(metric_schema).encode())
        ch = {"/tf": w.channel("/tf", "protobuf", tf_sid),
              "/scene/rsus": w.channel("/scene/rsus", "protobuf", scene_sid),
              "/scene/vehicles": w.channel("/scene/vehicles", "protobuf", scene_sid),
              "/scene/beams": w.channel("/scene/beams", "protobuf", scene_sid),
              "/metrics": w.channel("/metrics", "json", met_sid)}
        w.metadata("view", {"source": str(log.path), "rate_hz": repr(rate_hz), "fixed_frame": WORLD_FRAME,
                            "display_frame": MAP_FRAME})
        if "manifest" in log.metadata:
            w.metadata("manifest", json_values(log.metadata["manifest"]))

        def put(topic: str, t_ns: int, data: bytes) -> None:
            w.write(ch[topic], t_ns, data, counts[topic])
            counts[topic] += 1

        radio = _RadioFrames(log)
        period_ns = int(round(1e9 / rate_hz))
        next_frame: int | None = None
        first = True
        for t_s, m in log.messages("/traffic/vehicles"):
            t_ns = int(round(t_s * 1e9))
            if first:
                first = False
                tf = FrameTransform(timestamp=_stamp(t_ns), parent_frame_id=WORLD_FRAME, child_frame_id=MAP_FRAME,
                                    translation=Vector3(x=0.0, y=0.0, z=0.0), rotation=_yaw(0.0))
                put("/tf", t_ns, tf.SerializeToString())
                put("/scene/rsus", t_ns, _rsu_scene(rsus, t_ns).SerializeToString())
            row = metrics.get(int(m.long_slot))
            if row is not None:
                put("/metrics", t_ns, json_text({"time_s": t_s, "long_slot": int(m.long_slot),
                                                 **row}).encode())
            if next_frame is not None and t_ns < next_frame - 1000:
                continue
            next_frame = t_ns + period_ns
            veh = _vehicle_arrays(m)
            put("/scene/vehicles", t_ns, _vehicle_scene(veh, registry, lanes, t_ns).SerializeToString())
            beams = radio.at(int(m.long_slot))
            if beams is not None:
                put("/scene/beams", t_ns, _beam_scene(beams, veh, rsus, t_ns).SerializeToString())
        w.close()
    except BaseException:
        w.discard()
        raise
    return counts


# ---------------------------------------------------------------------------------------------- inputs
def _registry(log: RunLog) -> dict[int, tuple[str, str]]:
    out: dict[int, tuple[str, str]] = {}
    for _, reg in log.messages("/vehicles/registry"):
        for i, vid, role in zip(reg["index"], reg["sumo_id"], reg["role"]):
            out[int(i)] = (vid, role)
    return out


def _lanes(log: RunLog) -> dict[int, str]:
    out: dict[int, str] = {}
    if "/traffic/lanes" in log.channels:
        for _, reg in log.messages("/traffic/lanes"):
            out.update(zip((int(i) for i in reg["index"]), reg["lane_id"]))
    return out


def _vehicle_arrays(m) -> dict[str, np.ndarray]:
    return {"index": np.array(m.index, np.int64), "x": np.array(m.x_m), "y": np.array(m.y_m),
            "z": np.array(m.z_m, float), "heading": np.array(m.heading_rad, float),
            "speed": np.array(m.speed_mps, float), "cav": np.array(m.is_cav, bool), "lane": np.array(m.lane)}


class _RadioFrames:
    """The /radio/slot message of each long-term slot, read lazily in time order."""

    def __init__(self, log: RunLog) -> None:
        self._it = iter(log.messages("/radio/slot")) if "/radio/slot" in log.channels else iter(())
        self._pending: Any = None
        """The next /radio/slot message not yet handed out (a decoded protobuf message)."""

    def at(self, long_slot: int):
        while True:
            if self._pending is None:
                nxt = next(self._it, None)
                if nxt is None:
                    return None
                self._pending = nxt[1]
            m = self._pending
            if m.long_slot < long_slot:
                self._pending = None
                continue
            if m.long_slot == long_slot:
                self._pending = None
                return m
            return None


def _slot_metrics(log: RunLog, rsu_ids: list[str]) -> dict[int, dict[str, float | None]]:
    """Per long-term slot: safety over its T short-term slots, deliveries, radio (where recorded)."""
    out: dict[int, dict[str, float | None]] = {}
    for _, m in log.messages("/safety/metrics"):
        row: dict[str, float | None] = {"cavs": int(m.slot_n_cavs[0]) if len(m.slot_n_cavs) else 0}
        for view, name in (("truth", ""), ("own", "view_")):
            ttc = np.array(getattr(m, f"{view}_ttc_s"), float)
            n = ttc.size
            finite = ttc[np.isfinite(ttc)]
            risky = int(np.count_nonzero(getattr(m, f"{view}_risky")))
            row[f"{name}instances"] = n
            row[f"{name}risky"] = risky
            row[f"{name}cr_ratio"] = risky / n if n else None
            row[f"{name}ttc_min_s"] = float(finite.min()) if finite.size else None
            row[f"{name}spacing_error_mean_m"] = (float(np.abs(getattr(m, f"{view}_spacing_error_m")).sum()) / n
                                                  if n else None)
        out[int(m.long_slot)] = row
    if "/agents/requests" in log.channels:
        for _, m in log.messages("/agents/requests"):
            row = out.setdefault(int(m.long_slot), {})
            row.update(requests=len(m.request_cav), delivered=len(m.delivered_cav), failed=len(m.failed_cav))
    if "/radio/slot" in log.channels:
        for _, m in log.messages("/radio/slot"):
            row = out.setdefault(int(m.long_slot), {})
            slots = max(len(m.slot_sub_slot), 1)
            sinr = np.array(m.entry_sinr_db, float)
            sinr = sinr[np.isfinite(sinr)]
            pairs = len(m.pair_rsu)
            row["sum_rate_mbps"] = float(np.sum(m.rate_bps)) / slots / 1e6
            row["sinr_mean_db"] = float(sinr.mean()) if sinr.size else None
            row["sensed_pairs"] = pairs / slots
            row["detection_ratio"] = int(np.count_nonzero(m.pair_detected)) / pairs if pairs else None
            if rsu_ids:
                per = np.bincount(np.array(m.pair_rsu, np.int64), minlength=len(rsu_ids))
                for i, rid in enumerate(rsu_ids):
                    row[f"{rid}_pairs"] = int(per[i]) / slots
    return out


# ---------------------------------------------------------------------------------------------- scenes
def _rsu_scene(rsus: list[tuple[str, np.ndarray]], t_ns: int) -> SceneUpdate:
    entities = []
    for rid, pos in rsus:
        h = max(float(pos[2]), 1.0)
        entities.append(SceneEntity(
            timestamp=_stamp(t_ns), frame_id=MAP_FRAME, id=f"rsu/{rid}", frame_locked=True,
            metadata=[KeyValuePair(key="rsu", value=rid), KeyValuePair(key="height_m", value=f"{h:.1f}")],
            cylinders=[CylinderPrimitive(
                pose=Pose(position=Vector3(x=float(pos[0]), y=float(pos[1]), z=h / 2.0), orientation=_yaw(0.0)),
                size=Vector3(x=MAST_DIAMETER_M, y=MAST_DIAMETER_M, z=h), bottom_scale=1.0, top_scale=0.6,
                color=_color(RSU_RGBA))],
            texts=[TextPrimitive(
                pose=Pose(position=Vector3(x=float(pos[0]), y=float(pos[1]), z=h + 2.0), orientation=_yaw(0.0)),
                billboard=True, font_size=14.0, scale_invariant=True, color=_color((1.0, 1.0, 1.0, 1.0)),
                text=rid)]))
    return SceneUpdate(entities=entities)


def _vehicle_scene(v: dict, registry: dict, lanes: dict, t_ns: int) -> SceneUpdate:
    stamp = _stamp(t_ns)
    cav_c, hdv_c = _color(CAV_RGBA), _color(HDV_RGBA)
    arrow_c = _color((1.0, 1.0, 1.0, 1.0))
    entities = []
    for i in range(v["index"].size):
        idx = int(v["index"][i])
        vid, role = registry.get(idx, (f"#{idx}", "?"))
        psi = float(v["heading"][i])
        x, y, z = float(v["x"][i]), float(v["y"][i]), float(v["z"][i])
        q = _yaw(psi)
        cav = bool(v["cav"][i])
        entities.append(SceneEntity(
            timestamp=stamp, frame_id=MAP_FRAME, id=f"veh/{vid}",
            metadata=[KeyValuePair(key="sumo_id", value=vid), KeyValuePair(key="role", value="CAV" if cav else "HDV"),
                      KeyValuePair(key="index", value=str(idx)),
                      KeyValuePair(key="speed_mps", value=f"{float(v['speed'][i]):.2f}"),
                      KeyValuePair(key="lane", value=lanes.get(int(v["lane"][i]), str(int(v["lane"][i]))))],
            cubes=[CubePrimitive(pose=Pose(position=Vector3(x=x, y=y, z=z + VEHICLE_HEIGHT_M / 2.0), orientation=q),
                                 size=Vector3(x=4.5, y=VEHICLE_WIDTH_M, z=VEHICLE_HEIGHT_M),
                                 color=cav_c if cav else hdv_c)],
            arrows=[ArrowPrimitive(pose=Pose(position=Vector3(x=x - 1.2 * math.cos(psi), y=y - 1.2 * math.sin(psi),
                                                              z=z + VEHICLE_HEIGHT_M + 0.2), orientation=q),
                                   shaft_length=2.0, shaft_diameter=0.25, head_length=0.8, head_diameter=0.6,
                                   color=arrow_c)]))
    return SceneUpdate(deletions=[SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletion.ALL)],
                       entities=entities)


def _beam_scene(m, v: dict, rsus: list[tuple[str, np.ndarray]], t_ns: int) -> SceneUpdate:
    """Beams of the first recorded short-term slot of the long-term slot ``m`` (a /radio/slot message)."""
    stamp = _stamp(t_ns)
    first = m.slot_sub_slot[0] if len(m.slot_sub_slot) else 0
    pos = {int(i): (float(x), float(y), float(z) + 1.5) for i, x, y, z in zip(v["index"], v["x"], v["y"], v["z"])}
    e_sel = np.array(m.entry_sub_slot, np.int64) == first
    ev = np.array(m.entry_vehicle, np.int64)[e_sel]
    sinr = np.array(m.entry_sinr_db, float)[e_sel]
    mean_sinr: dict[int, float] = {}
    if ev.size:
        order = np.argsort(ev, kind="stable")
        uniq, start = np.unique(ev[order], return_index=True)
        ok = np.isfinite(sinr[order])
        sums = np.add.reduceat(np.where(ok, sinr[order], 0.0), start)
        cnt = np.add.reduceat(ok.astype(float), start)
        mean_sinr = {int(u): (s / c if c else math.nan) for u, s, c in zip(uniq, sums, cnt)}
    p_sel = np.array(m.pair_sub_slot, np.int64) == first
    pr = np.array(m.pair_rsu, np.int64)[p_sel]
    pv = np.array(m.pair_vehicle, np.int64)[p_sel]
    entities = []
    for r, (rid, rpos) in enumerate(rsus):
        points, colors = [], []
        for k in np.flatnonzero(pr == r).tolist():
            target = pos.get(int(pv[k]))
            if target is None:
                continue
            c = _color(sinr_rgba(mean_sinr.get(int(pv[k]), math.nan)))
            points += [Point3(x=float(rpos[0]), y=float(rpos[1]), z=float(rpos[2])),
                       Point3(x=target[0], y=target[1], z=target[2])]
            colors += [c, c]
        entities.append(SceneEntity(
            timestamp=stamp, frame_id=MAP_FRAME, id=f"beams/{rid}",
            metadata=[KeyValuePair(key="rsu", value=rid), KeyValuePair(key="beams", value=str(len(points) // 2))],
            lines=[LinePrimitive(type=LinePrimitive.LINE_LIST, pose=Pose(position=Vector3(), orientation=_yaw(0.0)),
                                 thickness=BEAM_THICKNESS_M, scale_invariant=False, points=points,
                                 color=_color(NO_SINR_RGBA), colors=colors)] if points else []))
    return SceneUpdate(entities=entities)
