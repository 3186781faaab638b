"""The log's channels and their schemas (issue 5).

Heavy streams are *columnar* protobuf: one message per long-term slot, each column a packed repeated field.
Columns of equal length form a *group* (e.g. the sensed pairs); the channel metadata ``groups`` lists them, so
a reader can tell which columns belong together without knowing this module. Streams of short-term slots hold
the rows of all T slots of the long-term slot, and each of their groups has a ``<group>_sub_slot`` column
(t = 0 … T−1; the row's time is ``time_s + t·short_slot_s``). Low-rate streams are JSON with a JSON Schema.
Vehicles are stable integer indices (``/vehicles/registry`` maps them to SUMO ids).

The protobuf descriptors are built here with ``descriptor_pb2`` (no protoc step). Every channel embeds its
``FileDescriptorSet``, so any protobuf reader (Python, protobufjs in Foxglove) decodes the messages.
Messages are encoded from NumPy with :mod:`isac_cosim.recording.wire`.
"""

from __future__ import annotations

import dataclasses
import json
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from isac_cosim.recording import wire
from isac_cosim.sim.records import RunStats

PACKAGE = "isac_cosim.log"
FORMAT_VERSION = "1"
"""Bumped when a channel changes incompatibly; stored in the ``recording`` metadata."""

_FD = descriptor_pb2.FieldDescriptorProto
_PROTO_TYPES = {
    "double": _FD.TYPE_DOUBLE, "float": _FD.TYPE_FLOAT, "uint32": _FD.TYPE_UINT32, "uint64": _FD.TYPE_UINT64,
    "sint32": _FD.TYPE_SINT32, "sint64": _FD.TYPE_SINT64, "bool": _FD.TYPE_BOOL, "string": _FD.TYPE_STRING,
    "fixed32": _FD.TYPE_FIXED32, "sfixed32": _FD.TYPE_SFIXED32, "sfixed64": _FD.TYPE_SFIXED64,
}
_WIRE_TYPES = {"double": wire.WIRE_I64, "float": wire.WIRE_I32, "uint32": wire.WIRE_VARINT,
               "uint64": wire.WIRE_VARINT, "sint32": wire.WIRE_VARINT, "sint64": wire.WIRE_VARINT,
               "bool": wire.WIRE_VARINT, "string": wire.WIRE_LEN,
               "fixed32": wire.WIRE_I32, "sfixed32": wire.WIRE_I32, "sfixed64": wire.WIRE_I64}
NUMPY_DTYPES = {"double": np.float64, "float": np.float32, "uint32": np.int64, "uint64": np.int64,
                "sint32": np.int64, "sint64": np.int64, "bool": np.bool_, "string": object, "fixed32": np.int64,
                "sfixed32": np.int64, "sfixed64": np.int64}
"""dtype of a decoded column (integers widen to int64 so that indices and −1 pads mix freely)."""


@dataclass(frozen=True)
class Col:
    """One field: a scalar of the message or a column of a group. ``kind`` is a protobuf scalar type."""

    name: str
    kind: str
    doc: str = ""


@dataclass(frozen=True)
class MessageSpec:
    """A protobuf message of the log: scalars, then groups of equal-length packed columns."""

    name: str
    doc: str
    scalars: tuple[Col, ...]
    groups: tuple[tuple[str, tuple[Col, ...]], ...] = ()

    @property
    def full_name(self) -> str:
        """The message's protobuf full name, ``<package>.<name>`` (the MCAP schema name)."""
        return f"{PACKAGE}.{self.name}"

    def fields(self) -> list[tuple[int, Col, bool]]:
        """(field number, column, repeated) in field-number order."""
        out = [(i + 1, c, False) for i, c in enumerate(self.scalars)]
        for _, cols in self.groups:
            out.extend((len(out) + 1, c, True) for c in cols)
        return out

    def group_columns(self) -> dict[str, list[str]]:
        """{group name: its column names}: the columns of each group share one length (a row per element)."""
        return {g: [c.name for c in cols] for g, cols in self.groups}

    # ------------------------------------------------------------------------------------------ descriptors
    def descriptor(self) -> descriptor_pb2.DescriptorProto:
        """The protobuf ``DescriptorProto`` of the message: scalars optional, group columns repeated (packed)."""
        msg = descriptor_pb2.DescriptorProto(name=self.name)
        for number, col, repeated in self.fields():
            msg.field.add(name=col.name, number=number, type=_PROTO_TYPES[col.kind],
                          label=_FD.LABEL_REPEATED if repeated else _FD.LABEL_OPTIONAL)
        return msg

    def file_descriptor(self) -> descriptor_pb2.FileDescriptorProto:
        """A proto3 ``FileDescriptorProto`` holding just this message (``isac_cosim/log/<name>.proto``)."""
        return descriptor_pb2.FileDescriptorProto(
            name=f"isac_cosim/log/{self.name}.proto", package=PACKAGE, syntax="proto3",
            message_type=[self.descriptor()])

    def file_descriptor_set(self) -> bytes:
        """The schema data of the MCAP channel (a serialized FileDescriptorSet)."""
        return descriptor_pb2.FileDescriptorSet(file=[self.file_descriptor()]).SerializeToString()

    def message_class(self) -> type:
        """A generated protobuf class for this message (tests and readers)."""
        pool = descriptor_pool.DescriptorPool()
        pool.Add(self.file_descriptor())
        return message_factory.GetMessageClass(pool.FindMessageTypeByName(self.full_name))

    # ------------------------------------------------------------------------------------------ encoding
    def encoder(self) -> Callable[[Mapping[str, Any]], bytes]:
        """A function mapping {field name: scalar or array} to the wire bytes; missing names are left out."""
        plan = [(col.name, _field_encoder(number, col, repeated)) for number, col, repeated in self.fields()]

        def encode(values: Mapping[str, Any]) -> bytes:
            parts: list = []
            get = values.get
            for name, enc in plan:
                v = get(name)
                if v is not None:
                    enc(v, parts)
            return b"".join(parts)

        return encode


def _field_encoder(number: int, col: Col, repeated: bool) -> Callable[[Any, list], None]:
    """``(value, parts)`` → appends the field's encoding to ``parts``."""
    kind = col.kind
    if repeated:
        if kind == "string":
            t = wire.tag(number, wire.WIRE_LEN)
            return lambda v, parts: parts.extend(wire.scalar_string(t, s) or t + b"\x00" for s in v)
        return wire.packed_encoder(number, kind)
    t = wire.tag(number, _WIRE_TYPES[kind])
    scalars: dict[str, Callable[[bytes, Any], bytes]] = {
        "double": wire.scalar_double, "float": wire.scalar_float, "uint32": wire.scalar_varint,
        "uint64": wire.scalar_varint, "bool": lambda tg, v: wire.scalar_varint(tg, bool(v)),
        "sint32": wire.scalar_svarint, "sint64": wire.scalar_svarint, "string": wire.scalar_string,
        "fixed32": lambda tg, v: tg + struct.pack("<I", v) if v else b"",
        "sfixed64": lambda tg, v: tg + struct.pack("<q", v) if v else b""}
    scalar = scalars[kind]
    return lambda v, parts: parts.append(scalar(t, v))


# ---------------------------------------------------------------------------------------------- messages
LONG_SCALARS = (Col("long_slot", "uint64", "long-term slot τ, counted from 0 at the first recorded slot"),
                Col("time_s", "double", "simulated time of the slot's start [s] (= the MCAP log time, in ns)"))
SHORT_SCALARS = LONG_SCALARS + (Col("short_slot_s", "double", "δ: short-term slot t starts at time_s + t·δ"),)


def _sub(group: str) -> Col:
    return Col(f"{group}_sub_slot", "uint32", "short-term slot t (0 … T−1) of the row")


def _short_group(name: str, cols: tuple[Col, ...]) -> tuple[str, tuple[Col, ...]]:
    """A group of per-short-term-slot rows: the rows of all T slots, tagged with their slot t."""
    return name, (_sub(name),) + cols


VEHICLES = MessageSpec(
    "VehicleStates", "Traffic snapshot at the start of a long-term slot: one row per vehicle in the network.",
    LONG_SCALARS,
    (("vehicle", (
        Col("index", "fixed32", "vehicle index (/vehicles/registry)"),
        Col("x_m", "double"), Col("y_m", "double"), Col("z_m", "float", "road height"),
        Col("speed_mps", "float"), Col("accel_mps2", "float"), Col("heading_rad", "float", "CCW from +x"),
        Col("lane", "fixed32", "lane index (/traffic/lanes)"), Col("lane_index", "uint32", "lane on its edge"),
        Col("lateral_offset_m", "float"), Col("is_cav", "bool"),
        Col("leader", "sfixed32", "vehicle index of the leader (CAVs only), −1 if none"),
        Col("gap_m", "float", "bumper-to-bumper gap to the leader, +inf if none"),
        Col("allowed_speed_mps", "float", "NaN where not queried (HDVs)"),
    )),))

LEADER_VIEW = MessageSpec(
    "LeaderView", "What each CAV believes about its predecessor at the start of a long-term slot (MODEL 7).",
    LONG_SCALARS,
    (("cav", (
        Col("cav", "fixed32", "vehicle index of the CAV"), Col("gap_m", "float"), Col("gap_var_m2", "float"),
        Col("speed_mps", "float"), Col("speed_var_m2ps2", "float"), Col("accel_mps2", "float"),
        Col("age_s", "float"), Col("source", "uint32", "bits: 1 on-board, 2 V2X, 4 ISAC"),
    )),))

VOI = MessageSpec(
    "VoIScores", "Candidates and their value of information for one long-term slot (MODEL 8).",
    LONG_SCALARS,
    (("candidate", (
        Col("candidate_cav", "fixed32"), Col("candidate_target", "fixed32", "vehicle index of the candidate HDV"),
        Col("candidate_rank", "uint32", "0 = nearest"), Col("candidate_distance_m", "float"),
        Col("candidate_ahead", "bool"), Col("candidate_voi_bits", "float", "short-term VoI, NaN if none"),
        Col("candidate_selected", "bool"), Col("candidate_age_s", "float"), Col("candidate_ttc_s", "float"),
    )), ("broadcast", (
        Col("broadcast_cav", "fixed32"), Col("broadcast_source", "fixed32", "CAV whose broadcast is a candidate"),
        Col("broadcast_rank", "uint32"), Col("broadcast_voi_bits", "float", "long-term VoI, NaN if none"),
    ))))

ACTIONS = MessageSpec(
    "Actions", "Long-term decisions of the policy: CAV controls and V2X subscriptions.",
    LONG_SCALARS,
    (("cav", (Col("cav", "fixed32"), Col("u_mps2", "float", "acceleration command"),
              Col("alpha_rad", "float", "steering command"))),
     ("subscribe", (Col("subscribe_cav", "fixed32"),
                    Col("subscribe_source", "fixed32", "CAV whose broadcast it receives")))))

REQUESTS = MessageSpec(
    "Requests", "Short-term decisions of the T short-term slots of a long-term slot and their outcome: sensing "
    "requests β and per-CAV deliveries.",
    SHORT_SCALARS,
    (_short_group("request", (Col("request_cav", "fixed32"), Col("request_target", "fixed32"))),
     _short_group("delivered", (Col("delivered_cav", "fixed32"),)),
     _short_group("failed", (Col("failed_cav", "fixed32"),))))

ALLOCATION = MessageSpec(
    "Allocation", "Serving clusters and RU counts of the recorded short-term slots of a long-term slot (MODEL 5); "
    "the assigned (vehicle, RU) entries ρ = 1 are the entry rows of /radio/slot, with their SINR.",
    SHORT_SCALARS + (Col("n_ru", "uint32", "K"), Col("cluster_size", "uint32")),
    (_short_group("vehicle", (Col("vehicle", "fixed32", "vehicles with RUs"), Col("vehicle_n_ru", "uint32"))),
     _short_group("cluster", (Col("cluster_vehicle", "fixed32"),
                              Col("cluster_rsu", "sint32", "nearest first, −1 pads")))))

RADIO = MessageSpec(
    "RadioSlots", "Radio outcome of the recorded short-term slots of a long-term slot (MODEL 2–6): rates, SINR "
    "per RU entry, sensing per (RSU, vehicle) pair.",
    SHORT_SCALARS,
    (_short_group("slot", (Col("slot_coherent", "bool", "joint transmission combined coherently"),)),
     _short_group("vehicle", (
         Col("vehicle", "fixed32"), Col("rate_bps", "float", "0 for HDVs"),
         Col("est_valid", "bool", "fused ISAC position estimate available"),
         Col("est_x_m", "float"), Col("est_y_m", "float"), Col("est_var_x_m2", "float"),
         Col("est_cov_xy_m2", "float"), Col("est_var_y_m2", "float"),
     )), _short_group("entry", (
         Col("entry_vehicle", "fixed32"), Col("entry_ru", "fixed32", "an RU assigned to the vehicle (ρ = 1)"),
         Col("entry_sinr_db", "float", "SINR Γ on that RU"),
     )), _short_group("pair", (
         Col("pair_rsu", "uint32"), Col("pair_vehicle", "fixed32"), Col("pair_n_ru", "uint32"),
         Col("pair_beam_gain_w", "float", "Σ over the pair's RUs of |ā(u)ᴴ f|² (beam gain toward the vehicle)"),
         Col("pair_snr_echo_db", "float"), Col("pair_crb_theta_rad2", "float"), Col("pair_crb_d_m2", "float"),
         Col("pair_crb_vr_m2ps2", "float"), Col("pair_detected", "bool"), Col("pair_d_hat_m", "float"),
         Col("pair_theta_hat_rad", "float"), Col("pair_vr_hat_mps", "float"),
     )), _short_group("geom", (
         Col("geom_rsu", "uint32"), Col("geom_vehicle", "fixed32"), Col("geom_d_m", "float"),
         Col("geom_u", "float"), Col("geom_vr_mps", "float", "radial speed"),
     ))))
"""``geom`` (every RSU × active vehicle) is written with ``recording.radio: all`` only."""


STATS_PREFIX = "stats_"
STATS_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(RunStats))
"""The run counters of ``/safety/metrics``: one ``stats_<name>`` column per :class:`RunStats` field (automatic)."""


def _stats_cols() -> tuple[Col, ...]:
    kinds = {f.name: "sfixed64" if isinstance(f.default, int) else "double" for f in dataclasses.fields(RunStats)}
    return tuple(Col(STATS_PREFIX + name, kinds[name], "increment of the RunStats counter during the slot")
                 for name in STATS_KEYS)


_SAFETY_COLS = (("cav", "fixed32", "vehicle index"), ("ttc_s", "float", "+inf when not closing"),
                ("threshold_s", "float", ""), ("risky", "bool", ""),
                ("spacing_error_m", "double", ""), ("velocity_error_mps", "double", ""))
SAFETY = MessageSpec(
    "SafetySlots", "MODEL 7 safety of the T short-term slots of a long-term slot, from the ground truth and from "
    "each CAV's own view, and the run-counter increments: everything the run summary is computed from.",
    SHORT_SCALARS,
    (_short_group("slot", (Col("slot_n_cavs", "uint32", "CAVs in the network (exposure)"),) + _stats_cols()),)
    + tuple(_short_group(view, tuple(Col(f"{view}_{n}", k, d) for n, k, d in _SAFETY_COLS))
            for view in ("truth", "own")))

PROTOBUF_CHANNELS: dict[str, MessageSpec] = {
    "/traffic/vehicles": VEHICLES,
    "/perception/estimates": LEADER_VIEW,
    "/voi/scores": VOI,
    "/agents/actions": ACTIONS,
    "/agents/requests": REQUESTS,
    "/radio/allocation": ALLOCATION,
    "/radio/slot": RADIO,
    "/safety/metrics": SAFETY,
}
RADIO_TOPICS = ("/radio/slot", "/radio/allocation")

# ---------------------------------------------------------------------------------------------- JSON channels
_STR_LIST = {"type": "array", "items": {"type": "string"}}
_INT_LIST = {"type": "array", "items": {"type": "integer"}}


def _object(title: str, description: str, properties: dict, required: list[str]) -> dict:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "description": description,
            "type": "object", "properties": properties, "required": required}


JSON_CHANNELS: dict[str, tuple[str, dict, dict[str, list[str]]]] = {
    "/vehicles/registry": ("isac_cosim.log.VehicleRegistry", _object(
        "VehicleRegistry", "Vehicle indices registered in this slot (full = every index so far, written at the "
        "start of each file).",
        {"time_s": {"type": "number"}, "full": {"type": "boolean"}, "index": _INT_LIST, "sumo_id": _STR_LIST,
         "role": {"type": "array", "items": {"enum": ["CAV", "HDV", "other", "?"]}}, "vtype": _STR_LIST,
         "length_m": {"type": "array", "items": {"type": ["number", "null"]}}},
        ["time_s", "full", "index", "sumo_id", "role", "vtype"]),
        {"vehicle": ["index", "sumo_id", "role", "vtype", "length_m"]}),
    "/traffic/lanes": ("isac_cosim.log.LaneRegistry", _object(
        "LaneRegistry", "Lane indices of /traffic/vehicles.lane registered in this slot.",
        {"time_s": {"type": "number"}, "full": {"type": "boolean"}, "index": _INT_LIST, "lane_id": _STR_LIST},
        ["time_s", "full", "index", "lane_id"]), {"lane": ["index", "lane_id"]}),
    "/events": ("isac_cosim.log.TrafficEvents", _object(
        "TrafficEvents", "What SUMO reported during the step before this slot (SUMO ids; index −1 = never seen).",
        {"time_s": {"type": "number"},
         **{k: _STR_LIST for k in ("departed", "arrived", "teleport_start", "teleport_end")},
         **{f"{k}_index": _INT_LIST for k in ("departed", "arrived", "teleport_start", "teleport_end")},
         "collisions": {"type": "array", "items": {
             "type": "object", "properties": {"collider": {"type": "string"}, "victim": {"type": "string"},
                                              "type": {"type": "string"}},
             "required": ["collider", "victim", "type"]}}},
        ["time_s", "departed", "arrived", "teleport_start", "teleport_end", "collisions"]),
        {k: [k, f"{k}_index"] for k in ("departed", "arrived", "teleport_start", "teleport_end")}
        | {"collisions": ["collisions"]}),
    "/config": ("isac_cosim.log.RunConfig", _object(
        "RunConfig", "The resolved configuration, the run manifest and the recording settings (also stored as "
        "MCAP metadata).",
        {"config": {"type": "object"}, "manifest": {"type": "object"}, "recording": {"type": "object"}},
        ["config", "manifest", "recording"]), {}),
}


def channel_metadata(topic: str) -> dict[str, str]:
    """MCAP channel metadata: the column groups (JSON) and the message documentation."""
    if topic in PROTOBUF_CHANNELS:
        spec = PROTOBUF_CHANNELS[topic]
        return {"groups": json.dumps(spec.group_columns()), "doc": spec.doc}
    name, schema, groups = JSON_CHANNELS[topic]
    return {"groups": json.dumps(groups), "doc": schema["description"]}
