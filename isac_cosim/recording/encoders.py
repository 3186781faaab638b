"""One encoder per channel of the log: each builds the messages of one topic from the co-simulation's records.

Messages are columnar (:mod:`schemas`): vehicles are their stable indices (``/vehicles/registry``), lanes their
indices (``/traffic/lanes``). The encoders share the per-slot index arrays through two small context objects,
computed once per long-term slot:

* :class:`LongSlot`: the long-term slot's number τ, time and index arrays; the long-slot encoders
  (:class:`VehicleStates`, :class:`LeaderViews`, :class:`VoIScores`, :class:`Actions`, :class:`Events`) map a
  :class:`~isac_cosim.sim.records.LongSlotRecord` to one message;
* :class:`ShortSlots`: the T short-term slots of a long-term slot, whose rows are concatenated into one message
  per stream, each row tagged with its slot t (``<group>_sub_slot``); the short-slot encoders
  (:class:`SafetySlots`, :class:`Requests`, :class:`RadioAllocation`, :class:`RadioSlots`) map it to one message.
  The radio streams cover every ``radio_decimation``-th short-term slot only.

The stateful registries (:class:`VehicleRegistryTopic`, :class:`LaneRegistry`) write rows for what is new in a slot
and all rows at the start of every file; :class:`RunConfig` writes the ``/config`` message there.

An encoder returns the message bytes, or None when there is nothing to write. Callers run them under
``np.errstate(all="ignore")`` (dB of 0 is −inf, by design).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import numpy as np

from isac_cosim.jsonio import json_text
from isac_cosim.recording import schemas
from isac_cosim.sim.records import LongSlotRecord, ShortSlotRecord


def _json(obj: Any) -> bytes:
    return json_text(obj).encode()


def _db(x: np.ndarray) -> np.ndarray:
    """10·log10(x) (0 → −inf)."""
    return 10.0 * np.log10(x)


# ---------------------------------------------------------------------------------------------- slot context
@dataclass(frozen=True)
class LongSlot:
    """What the encoders of one long-term slot share. V vehicles in the snapshot, C CAVs."""

    number: int
    """τ, counted from 0 at the first recorded long-term slot."""
    time_s: float
    t_ns: int
    index: np.ndarray
    """(V,) int64 vehicle index of every snapshot row."""
    index_u4: np.ndarray
    """(V,) little-endian uint32 copy of ``index`` (the wire type of the index columns)."""
    lane: np.ndarray
    """(V,) int64 lane index (``/traffic/lanes``) of every snapshot row."""
    cav: np.ndarray
    """(C,) uint32 vehicle index of every CAV row (``record.cav_rows``)."""

    @classmethod
    def of(cls, record: LongSlotRecord, number: int, t_ns: int, lane: np.ndarray) -> LongSlot:
        """The context of long-term slot ``number`` from its record: the snapshot rows' vehicle indices (int64 and
        the uint32 wire copy), the CAV rows' indices, ``lane`` (V,) the rows' lane indices and the log time ``t_ns``."""
        index = np.asarray(record.vehicle_index, np.int64)
        index_u4 = index.astype("<u4")
        return cls(number, record.time_s, t_ns, index, index_u4, lane, index_u4.take(record.cav_rows))

    def scalars(self) -> dict[str, Any]:
        """The scalar fields every long-slot message starts with: ``long_slot`` (τ) and ``time_s`` [s]."""
        return {"long_slot": self.number, "time_s": self.time_s}


@dataclass
class RadioRows:
    """Row bookkeeping shared by ``/radio/allocation`` and ``/radio/slot`` (the recorded short-term slots).

    n recorded slots; V_a vehicles with RUs per slot, concatenated (N_v rows); N_e assigned (vehicle, RU) entries.
    """

    records: list[ShortSlotRecord]
    sub: np.ndarray
    """(n,) slot t of each recorded slot."""
    n_veh: np.ndarray
    """(n,) vehicles with RUs per slot."""
    offset: np.ndarray
    """(n,) first vehicle row of each slot."""
    vehicles: np.ndarray
    """(N_v,) vehicle index of each vehicle row."""
    v_sub: np.ndarray
    """(N_v,) slot t of each vehicle row."""
    n_entry: list[int]
    """entries per slot."""
    entry_row: np.ndarray
    """(N_e,) vehicle row of each entry."""
    entry_ru: np.ndarray
    """(N_e,) RU of each entry."""


class ShortSlots:
    """The short-term slots of one long-term slot, as the short-slot encoders see them.

    ``records``: every short-term slot (in order); ``radio_records``: those the radio streams record.
    """

    def __init__(self, slot: LongSlot, records: list[ShortSlotRecord], radio_records: list[ShortSlotRecord],
                 n_short: int, short_slot_s: float) -> None:
        self.slot = slot
        self.records = records
        self.radio_records = radio_records
        self.sub_dtype = np.dtype(np.uint8 if n_short < 256 else np.int64)
        self.sub = np.array([r.slot_index for r in records], self.sub_dtype)
        self.scalars = {**slot.scalars(), "short_slot_s": short_slot_s}

    @cached_property
    def radio(self) -> RadioRows:
        """The row bookkeeping of the recorded (radio-decimated) short-term slots, computed once and shared by
        ``/radio/allocation`` and ``/radio/slot``."""
        recs = self.radio_records
        sub = np.array([r.slot_index for r in recs], self.sub_dtype)
        veh_rows = [r.veh_rows for r in recs]
        n_veh = np.array([v.size for v in veh_rows], np.int64)
        offset = np.cumsum(n_veh) - n_veh
        vehicles = self.slot.index_u4.take(np.concatenate(veh_rows))
        entries = [r.allocation.entries for r in recs]
        n_entry = [e[0].size for e in entries]
        entry_row = np.concatenate([e[1] for e in entries]) + np.repeat(offset, n_entry)
        entry_ru = np.concatenate([e[0] for e in entries])
        return RadioRows(recs, sub, n_veh, offset, vehicles, np.repeat(sub, n_veh), n_entry, entry_row, entry_ru)


# ---------------------------------------------------------------------------------------------- base classes
class ProtobufEncoder:
    """A protobuf channel: subclasses build the ``{field name: scalar or column}`` values of one message."""

    topic: ClassVar[str]

    def __init__(self) -> None:
        self._encode = schemas.PROTOBUF_CHANNELS[self.topic].encoder()

    def values(self, *args: Any) -> Mapping[str, Any] | None:
        """The ``{field name: scalar or column}`` values of the channel's message for one slot (subclasses: a
        long-term slot's ``(record, slot)`` or a :class:`ShortSlots` batch), or None when there is nothing to write."""
        raise NotImplementedError

    def encode(self, *args: Any) -> bytes | None:
        """The protobuf bytes of the message of :meth:`values` (same arguments), or None when there is none."""
        values = self.values(*args)
        return None if values is None else self._encode(values)


# ---------------------------------------------------------------------------------------------- long-term slot
class VehicleStates(ProtobufEncoder):
    """``/traffic/vehicles``: the traffic snapshot, one row per vehicle."""

    topic = "/traffic/vehicles"

    def values(self, record: LongSlotRecord, slot: LongSlot) -> dict[str, Any]:
        snap = record.snapshot
        idx = slot.index
        lead = snap.leader_index
        pos = snap.pos_m
        return {
            **slot.scalars(), "index": slot.index_u4, "x_m": pos[:, 0], "y_m": pos[:, 1], "z_m": pos[:, 2],
            "speed_mps": snap.speed_mps, "accel_mps2": snap.accel_mps2, "heading_rad": snap.heading_rad,
            "lane": slot.lane, "lane_index": snap.lane_index, "lateral_offset_m": snap.lateral_offset_m,
            "is_cav": snap.is_cav, "leader": np.where(lead >= 0, idx.take(np.maximum(lead, 0)), -1) if idx.size
            else lead, "gap_m": snap.gap_m, "allowed_speed_mps": snap.allowed_speed_mps}


class LeaderViews(ProtobufEncoder):
    """``/perception/estimates``: what each CAV believes about its predecessor (MODEL 7)."""

    topic = "/perception/estimates"

    def values(self, record: LongSlotRecord, slot: LongSlot) -> dict[str, Any]:
        lv = record.leader
        return {**slot.scalars(), "cav": slot.cav, "gap_m": lv.gap_m, "gap_var_m2": lv.gap_var_m2,
                "speed_mps": lv.speed_mps, "speed_var_m2ps2": lv.speed_var_m2ps2, "accel_mps2": lv.accel_mps2,
                "age_s": lv.age_s, "source": lv.source}


class VoIScores(ProtobufEncoder):
    """``/voi/scores``: the candidates of every CAV and the candidate broadcasts, with their VoI (MODEL 8)."""

    topic = "/voi/scores"

    def values(self, record: LongSlotRecord, slot: LongSlot) -> dict[str, Any]:
        cand = record.candidates
        rows = np.asarray(cand.rows)
        n_c = rows.shape[1] if rows.ndim == 2 else 0
        flat = np.flatnonzero(rows.ravel() >= 0)
        ci, ck = (flat // n_c, flat % n_c) if n_c else (flat, flat)
        bc_rows = np.asarray(record.bc_rows)
        bi, bk = np.nonzero(bc_rows >= 0)
        idx32, cav = slot.index_u4, slot.cav

        def take(a: Any) -> np.ndarray:
            return np.asarray(a).ravel().take(flat)

        return {
            **slot.scalars(), "candidate_cav": cav.take(ci), "candidate_target": idx32.take(rows.ravel().take(flat)),
            "candidate_rank": ck, "candidate_distance_m": take(cand.distance_m), "candidate_ahead": take(cand.ahead),
            "candidate_voi_bits": take(cand.voi_bits), "candidate_selected": take(cand.selected),
            "candidate_age_s": take(cand.age_s), "candidate_ttc_s": take(cand.ttc_s),
            "broadcast_cav": cav.take(bi), "broadcast_source": idx32.take(bc_rows[bi, bk]), "broadcast_rank": bk,
            "broadcast_voi_bits": np.asarray(record.bc_voi)[bi, bk]}


class Actions(ProtobufEncoder):
    """``/agents/actions``: the CAV controls and V2X subscriptions of the long-term decision."""

    topic = "/agents/actions"

    def values(self, record: LongSlotRecord, slot: LongSlot) -> dict[str, Any]:
        ctl = record.controls
        cav = slot.cav
        values = {**slot.scalars(), "cav": cav, "u_mps2": ctl.u_mps2, "alpha_rad": ctl.alpha_rad}
        bc_rows = np.asarray(record.bc_rows)
        if ctl.subscribe is not None and bc_rows.size:
            si, sk = np.nonzero(np.asarray(ctl.subscribe, bool) & (bc_rows >= 0))
            values.update(subscribe_cav=cav.take(si), subscribe_source=slot.index_u4.take(bc_rows[si, sk]))
        return values


_EVENT_KINDS = ("departed", "arrived", "teleport_start", "teleport_end")


class Events:
    """``/events`` (JSON): what SUMO reported during the step before the slot; nothing when nothing happened."""

    topic = "/events"

    def __init__(self, registry: VehicleRegistryTopic) -> None:
        self._registry = registry

    def encode(self, record: LongSlotRecord, slot: LongSlot) -> bytes | None:
        """The JSON message of SUMO's events (departures, arrivals, teleports, collisions, with vehicle indices;
        −1 for ids never registered) before the slot, or None when nothing happened."""
        ev = record.snapshot.events
        if not (ev.departed or ev.arrived or ev.teleport_start or ev.teleport_end or ev.collisions):
            return None
        index_of = self._registry.index_of
        obj: dict[str, Any] = {"time_s": record.time_s}
        for key in _EVENT_KINDS:
            ids = list(getattr(ev, key))
            obj[key] = ids
            obj[f"{key}_index"] = [index_of.get(v, -1) for v in ids]
        obj["collisions"] = [{"collider": a, "victim": b, "type": c} for a, b, c in ev.collisions]
        return _json(obj)


# ---------------------------------------------------------------------------------------------- registries
RegistryRow = tuple[int, str, str, str, "float | None"]
"""(index, SUMO id, role CAV/HDV/?, vtype, length [m] or None)."""


class VehicleRegistryTopic:
    """``/vehicles/registry`` (JSON): vehicle index ↔ SUMO id, role, vtype and length.

    Rows are written for the indices handed out in a slot and, at the start of every file, for all indices so
    far (``full``). The co-simulation may register a vehicle it never saw in a snapshot (one that arrived during
    the step before the first slot); it gets role "?" and, should it appear later, a second row with its role.
    """

    topic = "/vehicles/registry"

    def __init__(self) -> None:
        self.index_of: dict[str, int] = {}
        self._rows: dict[int, RegistryRow] = {}
        self._unknown: dict[int, str] = {}

    def update(self, record: LongSlotRecord, slot: LongSlot) -> bytes | None:
        """The rows that ``record`` adds (new indices, and earlier unknown ones now in the snapshot)."""
        idx = slot.index
        if not record.new_vehicles and (not self._unknown or
                                        not np.isin(idx, np.fromiter(self._unknown, np.int64)).any()):
            return None
        snap = record.snapshot
        row_of = {i: r for r, i in enumerate(idx.tolist())}
        arrived = set(snap.events.arrived)
        rows: list[RegistryRow] = []
        for index, vid in record.new_vehicles:
            index = int(index)
            self.index_of[vid] = index
            r = row_of.get(index)
            if r is None:
                rows.append((index, vid, "?", "", None))
                if vid not in arrived:
                    self._unknown[index] = vid
            else:
                rows.append(self._row(snap, index, vid, r))
        for index in [i for i in self._unknown if i in row_of]:
            rows.append(self._row(snap, index, self._unknown.pop(index), row_of[index]))
        self._rows.update((row[0], row) for row in rows)
        return self._message(record.time_s, rows, full=False)

    def full(self, time_s: float) -> bytes | None:
        """The message with every registry row so far (``full: true``, written at the start of each file), or
        None before the first vehicle."""
        return self._message(time_s, list(self._rows.values()), full=True) if self._rows else None

    @staticmethod
    def _row(snap: Any, index: int, vid: str, row: int) -> RegistryRow:
        length = float(snap.length_m[row])
        return (index, vid, str(snap.role_labels()[row]), str(snap.vtype[row]),
                length if math.isfinite(length) else None)

    @staticmethod
    def _message(time_s: float, rows: list[RegistryRow], full: bool) -> bytes:
        return _json({"time_s": time_s, "full": full, "index": [r[0] for r in rows], "sumo_id": [r[1] for r in rows],
                      "role": [r[2] for r in rows], "vtype": [r[3] for r in rows],
                      "length_m": [r[4] for r in rows]})


class LaneRegistry:
    """``/traffic/lanes`` (JSON): lane index ↔ SUMO lane id, rows for new lanes and all rows at a file's start."""

    topic = "/traffic/lanes"

    def __init__(self) -> None:
        self._lanes: dict[str, int] = {}

    def indices(self, lane_id: np.ndarray, time_s: float) -> tuple[np.ndarray, bytes | None]:
        """(V,) int64 lane index of every row of ``lane_id``, and the message registering new lanes (or None)."""
        lanes = self._lanes
        ids = lane_id.tolist()
        try:
            return np.array(list(map(lanes.__getitem__, ids)), np.int64), None
        except KeyError:
            new = [x for x in dict.fromkeys(ids) if x not in lanes]
            start = len(lanes)
            lanes.update((x, start + i) for i, x in enumerate(new))
            message = _json({"time_s": time_s, "full": False, "index": list(range(start, start + len(new))),
                             "lane_id": new})
            return np.fromiter((lanes[x] for x in ids), np.int64, len(ids)), message

    def full(self, time_s: float) -> bytes | None:
        """The message with every lane registered so far (``full: true``, at the start of each file), or None
        before the first lane."""
        if not self._lanes:
            return None
        return _json({"time_s": time_s, "full": True, "index": list(self._lanes.values()),
                      "lane_id": list(self._lanes)})


class RunConfig:
    """``/config`` (JSON): the resolved configuration, the manifest and the recording settings, once per file
    (the ``segment`` entry of ``recording`` is set to the file's segment number)."""

    topic = "/config"

    def __init__(self, config: Mapping[str, Any], manifest: Mapping[str, Any], recording: Mapping[str, Any]) -> None:
        self._config = config
        self._manifest = manifest
        self._recording = recording

    def encode(self, segment: int) -> bytes:
        """The ``/config`` JSON message of file ``segment`` (the recording settings carry its number)."""
        return _json({"config": self._config, "manifest": self._manifest,
                      "recording": {**self._recording, "segment": segment}})


# ---------------------------------------------------------------------------------------------- short-term slots
_SAFETY_FIELDS = ("ttc_s", "threshold_s", "risky", "spacing_error_m", "velocity_error_mps")
_safety_fields_of = operator.attrgetter(*_SAFETY_FIELDS)


class SafetySlots(ProtobufEncoder):
    """``/safety/metrics``: MODEL 7 safety from the truth and each CAV's own view, CAV counts and the
    :class:`~isac_cosim.sim.records.RunStats` increments of every short-term slot (what replay needs).

    The counter columns are those of the schema (one ``stats_<name>`` per ``RunStats`` field), so a new counter
    needs no change here.
    """

    topic = "/safety/metrics"
    stats_keys: ClassVar[tuple[str, ...]] = schemas.STATS_KEYS

    def values(self, batch: ShortSlots) -> dict[str, Any]:
        recs = batch.records
        sub = batch.sub
        idx = batch.slot.index_u4
        out: dict[str, Any] = dict(batch.scalars)
        for view in ("truth", "own"):
            cav_rows = [getattr(r, f"{view}_cav_rows") for r in recs]
            out[f"{view}_sub_slot"] = np.repeat(sub, [a.size for a in cav_rows])
            out[f"{view}_cav"] = idx.take(np.concatenate(cav_rows))
            columns = zip(*map(_safety_fields_of, (getattr(r, view) for r in recs)))
            out.update(zip((f"{view}_{n}" for n in _SAFETY_FIELDS), map(list, columns)))
        out["slot_sub_slot"] = sub
        out["slot_n_cavs"] = np.array([r.n_cavs for r in recs], np.int64)
        keys = self.stats_keys
        table = np.array([[d.get(k, 0) for k in keys] for d in (r.stats_delta for r in recs)], np.float64)
        for j, key in enumerate(keys):
            out[schemas.STATS_PREFIX + key] = table[:, j]
        return out


class Requests(ProtobufEncoder):
    """``/agents/requests``: the sensing requests β of every short-term slot and the per-CAV deliveries."""

    topic = "/agents/requests"
    _GROUPS = (("request", "request_cav_rows"), ("delivered", "delivered_cav_rows"), ("failed", "failed_cav_rows"))

    def values(self, batch: ShortSlots) -> dict[str, Any]:
        recs = batch.records
        idx = batch.slot.index_u4
        out: dict[str, Any] = dict(batch.scalars)
        for group, attr in self._GROUPS:
            arrays = [getattr(r, attr) for r in recs]
            out[f"{group}_sub_slot"] = np.repeat(batch.sub, [a.size for a in arrays])
            out[f"{group}_cav"] = idx.take(np.concatenate(arrays))
        out["request_target"] = idx.take(np.concatenate([r.request_target_rows for r in recs]))
        return out


class RadioAllocation(ProtobufEncoder):
    """``/radio/allocation``: serving clusters and RU counts of the recorded short-term slots (MODEL 5)."""

    topic = "/radio/allocation"

    def values(self, batch: ShortSlots) -> dict[str, Any] | None:
        if not batch.radio_records:
            return None
        rows = batch.radio
        allocs = [r.allocation for r in rows.records]
        c_size = allocs[0].clusters.shape[1]
        return {
            **batch.scalars, "n_ru": allocs[0].rho.shape[1], "cluster_size": c_size,
            "vehicle_sub_slot": rows.v_sub, "vehicle": rows.vehicles,
            "vehicle_n_ru": np.bincount(rows.entry_row, minlength=rows.vehicles.size),
            "cluster_sub_slot": np.repeat(rows.v_sub, c_size), "cluster_vehicle": np.repeat(rows.vehicles, c_size),
            "cluster_rsu": np.concatenate([a.clusters for a in allocs])}


class RadioSlots(ProtobufEncoder):
    """``/radio/slot``: rates, SINR per assigned RU, fused estimates and sensing per (RSU, vehicle) pair of the
    recorded short-term slots (MODEL 2–6); with ``geometry`` (``recording.radio: all``) also every RSU × vehicle
    distance, direction cosine and radial speed.

    Columns are handed to the wire encoder as lists of per-slot arrays; it concatenates them into the wire dtype.
    """

    topic = "/radio/slot"
    _PAIR_FIELDS = ("pair_rsu", "n_ru", "beam_gain_w", "crb_theta_rad2", "crb_d_m2", "crb_vr_m2ps2", "detected",
                    "d_hat_m", "theta_hat_rad", "vr_hat_mps", "snr_echo_tot", "pair_veh")
    _VEHICLE_FIELDS = ("rate_bps", "est_valid", "est_xy_m", "est_cov_xy_m2", "sinr", "coherent")
    _get_pair = operator.attrgetter(*_PAIR_FIELDS)
    _get_vehicle = operator.attrgetter(*_VEHICLE_FIELDS)

    def __init__(self, geometry: bool) -> None:
        super().__init__()
        self.geometry = geometry

    def values(self, batch: ShortSlots) -> dict[str, Any] | None:
        if not batch.radio_records:
            return None
        rows = batch.radio
        cat = np.concatenate
        sub, vehicles, n_ru = rows.sub, rows.vehicles, rows.records[0].allocation.rho.shape[1]
        outs = [r.outcome for r in rows.records]
        pair = dict(zip(self._PAIR_FIELDS, map(list, zip(*map(self._get_pair, outs)))))
        veh = dict(zip(self._VEHICLE_FIELDS, map(list, zip(*map(self._get_vehicle, outs)))))
        est = cat(veh["est_xy_m"])
        cov = cat(veh["est_cov_xy_m2"])
        sinr = cat(veh["sinr"]).ravel().take(rows.entry_row * n_ru + rows.entry_ru)
        n_pair = [p.size for p in pair["pair_rsu"]]
        values = {
            **batch.scalars, "slot_sub_slot": sub, "slot_coherent": np.array(veh["coherent"], bool),
            "vehicle_sub_slot": rows.v_sub, "vehicle": vehicles, "rate_bps": veh["rate_bps"],
            "est_valid": veh["est_valid"], "est_x_m": est[:, 0], "est_y_m": est[:, 1],
            "est_var_x_m2": cov[:, 0, 0], "est_cov_xy_m2": cov[:, 0, 1], "est_var_y_m2": cov[:, 1, 1],
            "entry_sub_slot": np.repeat(sub, rows.n_entry), "entry_vehicle": vehicles.take(rows.entry_row),
            "entry_ru": rows.entry_ru, "entry_sinr_db": _db(sinr), "pair_sub_slot": np.repeat(sub, n_pair),
            "pair_vehicle": vehicles.take(cat(pair["pair_veh"]) + np.repeat(rows.offset, n_pair)),
            "pair_snr_echo_db": _db(cat(pair["snr_echo_tot"])), "pair_n_ru": pair["n_ru"],
            **{f"pair_{k.removeprefix('pair_')}": pair[k] for k in self._PAIR_FIELDS[:-2] if k != "n_ru"}}
        if self.geometry:
            shapes = [o.d_m.shape for o in outs]
            per_slot = np.split(vehicles, np.cumsum(rows.n_veh)[:-1])
            values.update(
                geom_sub_slot=np.repeat(sub, [a * b for a, b in shapes]),
                geom_rsu=[np.repeat(np.arange(a), b) for a, b in shapes],
                geom_vehicle=[np.tile(v, a) for v, (a, _) in zip(per_slot, shapes)],
                geom_d_m=[o.d_m.ravel() for o in outs], geom_u=[o.u.ravel() for o in outs],
                geom_vr_mps=[o.v_r_mps.ravel() for o in outs])
        return values


LONG_SLOT_ENCODERS = (VehicleStates, LeaderViews, VoIScores, Actions, Events)
SHORT_SLOT_ENCODERS = (SafetySlots, Requests, RadioAllocation, RadioSlots)

__all__ = ["Actions", "Events", "LaneRegistry", "LeaderViews", "LongSlot", "ProtobufEncoder", "RadioAllocation",
           "RadioRows", "RadioSlots", "Requests", "RunConfig", "SafetySlots", "ShortSlots", "VehicleRegistryTopic",
           "VehicleStates", "VoIScores"]
