"""The MCAP recorder: an observer of :class:`isac_cosim.sim.loop.CoSimulation` (issue 5).

Per long-term slot it writes ``/traffic/vehicles``, ``/perception/estimates``, ``/voi/scores``, ``/agents/actions``
and, when something changed, ``/vehicles/registry``, ``/traffic/lanes`` and ``/events``. The T short-term slots
of a long-term slot go into one message per stream, written when the long-term slot ends (rows of all T slots
concatenated, each tagged with its slot t): ``/safety/metrics``, ``/agents/requests`` and, unless
``recording.radio`` is ``none``, ``/radio/slot`` and ``/radio/allocation`` for every ``radio_decimation``-th
short-term slot. Per-column costs are thus paid once per long-term slot, not T times (measured: the per-short-slot
layout cost 3× more). Log time = simulated time in ns of the long-term slot's start.

The recorder keeps references to the T :class:`~isac_cosim.sim.loop.ShortSlotRecord` of the current long-term slot
until it ends, so the co-simulation must not modify arrays it has handed to observers.

Crash safety: files are written as ``*.part`` and renamed when closed; the open chunk is flushed every
``recording.flush_every_s`` simulated seconds, so a SIGKILL loses at most that much; :meth:`Recorder.close`
is idempotent, also runs at interpreter exit (atexit) and, used as a context manager, SIGTERM is turned into
KeyboardInterrupt (a clean shutdown) while the block runs. With ``recording.segment_s`` the log is split into
``run-0001.mcap``, ``run-0002.mcap``, … each a complete, self-describing file (metadata, ``/config`` and the
full vehicle and lane registries are repeated at its start).
"""

from __future__ import annotations

import atexit
import math
import operator
import signal
import threading
from pathlib import Path
from typing import Any

import numpy as np

from isac_cosim.config import Config, RecordingConfig, to_dict
from isac_cosim.recording import schemas
from isac_cosim.recording.mcapfile import (PART_SUFFIX, RUN_STEM, McapFile, flatten, json_text, json_values,
                                           segment_name)

NS = 1_000_000_000


_DEFERRED = (signal.SIGINT, signal.SIGTERM)
_SAFETY_FIELDS = ("ttc_s", "threshold_s", "risky", "spacing_error_m", "velocity_error_mps")
_SAFETY_FIELDS_OF = operator.attrgetter(*_SAFETY_FIELDS)


def _ns(time_s: float) -> int:
    return int(round(time_s * NS))


def _json(obj: Any) -> bytes:
    return json_text(obj).encode()


def _db(x: np.ndarray) -> np.ndarray:
    """10·log10(x); callers run under ``np.errstate(all="ignore")`` (0 → −inf)."""
    return 10.0 * np.log10(x)


def _registry_row(snap, index: int, vid: str, row: int) -> tuple:  # noqa: ANN001
    length = float(snap.length_m[row])
    return (index, vid, "CAV" if snap.is_cav[row] else "HDV", str(snap.vtype[row]),
            length if math.isfinite(length) else None)


class _Deferred:
    """Hold SIGINT/SIGTERM while the log is written (POSIX); they are delivered right after the block.

    Python raises KeyboardInterrupt at an arbitrary bytecode; inside the mcap Writer that could leave a torn
    record in the open chunk. Blocking the signals around each write costs two syscalls per long-term slot.
    """

    __slots__ = ("_old",)
    enabled = hasattr(signal, "pthread_sigmask")

    def __enter__(self) -> None:
        self._old = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED) if self.enabled else None

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self._old)


class Recorder:
    """Writes one run's log into ``out_dir``; see the module docstring.

    ``config`` is the run's resolved configuration (its ``recording`` section applies), ``manifest`` the run
    manifest (stored as metadata; its ``rsus`` feed the Foxglove view), ``long_slot_s`` Δ.
    """

    def __init__(self, out_dir: Path, config: Config, manifest: dict, long_slot_s: float) -> None:
        self.out_dir = Path(out_dir)
        self.config = config
        self.settings: RecordingConfig = config.recording
        self.manifest = manifest
        self.long_slot_s = float(long_slot_s)
        self.n_short = config.time.short_slots
        self.radio_mode = self.settings.radio
        self.decimation = self.settings.radio_decimation
        self._flush_ns = _ns(self.settings.flush_every_s)
        self._segment_ns = None if self.settings.segment_s is None else _ns(self.settings.segment_s)
        self._encoders = {topic: spec.encoder() for topic, spec in schemas.PROTOBUF_CHANNELS.items()}
        self._topics = [t for t in (*schemas.PROTOBUF_CHANNELS, *schemas.JSON_CHANNELS)
                        if self.radio_mode != "none" or t not in schemas.RADIO_TOPICS]
        self._seq: dict[str, int] = {t: 0 for t in self._topics}
        self._registry: dict[str, int] = {}
        self._registry_rows: dict[int, tuple[int, str, str, str, float | None]] = {}
        self._unknown: dict[int, str] = {}
        self._lanes: dict[str, int] = {}
        self._index = np.zeros(0, np.int64)
        self._index_u4 = np.zeros(0, "<u4")
        self._pending: list[tuple[int, Any]] = []
        self._long_t = (0, 0.0)
        self._stats_keys = [c.name.removeprefix(schemas.STATS_PREFIX) for c in dict(schemas.SAFETY.groups)["slot"]
                            if c.name.startswith(schemas.STATS_PREFIX)]
        self._long = -1
        self._short = -1
        self._last_flush_ns: int | None = None
        self._segment = 0
        self._segment_start_ns: int | None = None
        self._file: McapFile | None = None
        self._needs_preamble = True
        self.paths: list[Path] = []
        self.closed = False
        self._old_sigterm: Any = None
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._remove_stale()
        self._open_file()
        atexit.register(self._close_at_exit)

    # ------------------------------------------------------------------------------------------ files
    def _remove_stale(self) -> None:
        """Remove an earlier run's log files from the run directory (they would mix with this run's segments)."""
        for p in self.out_dir.glob(f"{RUN_STEM}*.mcap*"):
            name = p.name.removesuffix(PART_SUFFIX)
            if name == segment_name(None) or (name.startswith(f"{RUN_STEM}-") and name[4:-5].isdigit()):
                p.unlink()

    def _open_file(self) -> None:
        self._segment += 1
        name = segment_name(self._segment if self._segment_ns is not None else None)
        f = McapFile(self.out_dir / name)
        f.metadata("recording", {
            "format": schemas.FORMAT_VERSION, "radio": self.radio_mode, "radio_decimation": str(self.decimation),
            "flush_every_s": repr(self.settings.flush_every_s), "segment": str(self._segment),
            "segment_s": "" if self.settings.segment_s is None else repr(self.settings.segment_s),
            "long_slot_s": repr(self.long_slot_s), "short_slots": str(self.n_short),
            "time": "log time = simulated time in ns (SUMO clock)"})
        f.metadata("config", flatten("", to_dict(self.config), {}))
        f.metadata("manifest", json_values(self.manifest))
        self._ids = {t: f.log_channel(t) for t in self._topics}
        self._file = f
        self._needs_preamble = True
        self.paths.append(f.path)

    def _preamble(self, t_ns: int, time_s: float) -> None:
        """Messages that make a file self-describing: the config and the full registries so far."""
        self._needs_preamble = False
        rec = {"mode": self.radio_mode, "radio_decimation": self.decimation, "segment": self._segment,
               "long_slot_s": self.long_slot_s, "short_slots": self.n_short}
        self._write_json("/config", t_ns, {"config": to_dict(self.config), "manifest": self.manifest,
                                           "recording": rec})
        if self._registry_rows:
            self._write_registry(t_ns, time_s, list(self._registry_rows.values()), full=True)
        if self._lanes:
            self._write_json("/traffic/lanes", t_ns, {"time_s": time_s, "full": True,
                                                      "index": list(self._lanes.values()),
                                                      "lane_id": list(self._lanes)})

    def _write(self, topic: str, t_ns: int, data: bytes) -> None:
        seq = self._seq[topic]
        self._seq[topic] = seq + 1
        assert self._file is not None
        self._file.write(self._ids[topic], t_ns, data, seq)

    def _write_json(self, topic: str, t_ns: int, obj: Any) -> None:
        self._write(topic, t_ns, _json(obj))

    def _write_proto(self, topic: str, t_ns: int, values: dict) -> None:
        self._write(topic, t_ns, self._encoders[topic](values))

    def _write_registry(self, t_ns: int, time_s: float, rows: list, full: bool) -> None:
        self._write_json("/vehicles/registry", t_ns, {
            "time_s": time_s, "full": full, "index": [r[0] for r in rows], "sumo_id": [r[1] for r in rows],
            "role": [r[2] for r in rows], "vtype": [r[3] for r in rows], "length_m": [r[4] for r in rows]})

    # ------------------------------------------------------------------------------------------ observer
    def on_long_slot(self, record) -> None:  # noqa: ANN001  (cosim.LongSlotRecord)
        if self.closed:
            return
        with _Deferred(), np.errstate(all="ignore"):
            self._write_short_slots()
            self._long_slot(record)

    def on_short_slot(self, record) -> None:  # noqa: ANN001  (cosim.ShortSlotRecord)
        """Keep the record; the T short-term slots are written together when the long-term slot ends."""
        if not self.closed:
            self._short += 1
            self._pending.append((self._short, record))

    def _long_slot(self, record) -> None:  # noqa: ANN001
        t_ns = _ns(record.time_s)
        self._maybe_flush_or_rotate(t_ns)
        if self._needs_preamble:
            self._preamble(t_ns, record.time_s)
        self._long += 1
        self._long_t = (t_ns, record.time_s)
        snap = record.snapshot
        idx = np.asarray(record.vehicle_index, np.int64)
        self._index = idx
        self._index_u4 = idx.astype("<u4")
        if record.new_vehicles or self._unknown:
            self._register(record, idx, t_ns)
        lane = self._lane_indices(snap.lane_id, t_ns, record.time_s)
        base = {"long_slot": self._long, "time_s": record.time_s}
        lead = snap.leader_index
        pos = snap.pos_m
        idx32 = self._index_u4
        self._write_proto("/traffic/vehicles", t_ns, {
            **base, "index": idx32, "x_m": pos[:, 0], "y_m": pos[:, 1], "z_m": pos[:, 2],
            "speed_mps": snap.speed_mps, "accel_mps2": snap.accel_mps2, "heading_rad": snap.heading_rad,
            "lane": lane, "lane_index": snap.lane_index, "lateral_offset_m": snap.lateral_offset_m,
            "is_cav": snap.is_cav, "leader": np.where(lead >= 0, idx.take(np.maximum(lead, 0)), -1) if idx.size
            else lead, "gap_m": snap.gap_m, "allowed_speed_mps": snap.allowed_speed_mps})
        cav = idx32.take(record.cav_rows)
        lv = record.leader
        self._write_proto("/perception/estimates", t_ns, {
            **base, "cav": cav, "gap_m": lv.gap_m, "gap_var_m2": lv.gap_var_m2, "speed_mps": lv.speed_mps,
            "speed_var_m2ps2": lv.speed_var_m2ps2, "accel_mps2": lv.accel_mps2, "age_s": lv.age_s,
            "source": lv.source})
        cand = record.candidates
        rows = np.asarray(cand.rows)
        n_c = rows.shape[1] if rows.ndim == 2 else 0
        flat = np.flatnonzero(rows.ravel() >= 0)
        ci, ck = (flat // n_c, flat % n_c) if n_c else (flat, flat)
        bc_rows = np.asarray(record.bc_rows)
        bi, bk = np.nonzero(bc_rows >= 0)

        def take(a):  # noqa: ANN001, ANN202
            return np.asarray(a).ravel().take(flat)

        self._write_proto("/voi/scores", t_ns, {
            **base, "candidate_cav": cav.take(ci), "candidate_target": idx32.take(rows.ravel().take(flat)),
            "candidate_rank": ck, "candidate_distance_m": take(cand.distance_m), "candidate_ahead": take(cand.ahead),
            "candidate_voi_bits": take(cand.voi_bits), "candidate_selected": take(cand.selected),
            "candidate_age_s": take(cand.age_s), "candidate_ttc_s": take(cand.ttc_s),
            "broadcast_cav": cav.take(bi), "broadcast_source": idx32.take(bc_rows[bi, bk]), "broadcast_rank": bk,
            "broadcast_voi_bits": np.asarray(record.bc_voi)[bi, bk]})
        ctl = record.controls
        values = {**base, "cav": cav, "u_mps2": ctl.u_mps2, "alpha_rad": ctl.alpha_rad}
        if ctl.subscribe is not None and bc_rows.size:
            si, sk = np.nonzero(np.asarray(ctl.subscribe, bool) & (bc_rows >= 0))
            values.update(subscribe_cav=cav.take(si), subscribe_source=idx32.take(bc_rows[si, sk]))
        self._write_proto("/agents/actions", t_ns, values)
        ev = snap.events
        if ev.departed or ev.arrived or ev.teleport_start or ev.teleport_end or ev.collisions:
            obj: dict[str, Any] = {"time_s": record.time_s}
            for key in ("departed", "arrived", "teleport_start", "teleport_end"):
                ids = list(getattr(ev, key))
                obj[key] = ids
                obj[f"{key}_index"] = [self._registry.get(v, -1) for v in ids]
            obj["collisions"] = [{"collider": a, "victim": b, "type": c} for a, b, c in ev.collisions]
            self._write_json("/events", t_ns, obj)

    def _write_short_slots(self) -> None:
        """Write the pending short-term slots of the current long-term slot as one message per stream.

        Rows of all slots are concatenated; the ``<group>_sub_slot`` column says which slot each row is from.
        """
        pending = self._pending
        if not pending:
            return
        self._pending = []
        t_ns, time_s = self._long_t
        idx = self._index_u4
        recs = [r for _, r in pending]
        sub = np.array([r.slot_index for r in recs], np.uint8 if self.n_short < 256 else np.int64)
        base = {"long_slot": self._long, "time_s": time_s, "short_slot_s": self.long_slot_s / self.n_short}
        out: dict[str, Any] = dict(base)
        cat = np.concatenate

        for view in ("truth", "own"):
            cav_rows = [getattr(r, f"{view}_cav_rows") for r in recs]
            out[f"{view}_sub_slot"] = np.repeat(sub, [a.size for a in cav_rows])
            out[f"{view}_cav"] = idx.take(cat(cav_rows))
            columns = zip(*map(_SAFETY_FIELDS_OF, (getattr(r, view) for r in recs)))
            out.update(zip((f"{view}_{n}" for n in _SAFETY_FIELDS), map(list, columns)))
        out["slot_sub_slot"] = sub
        out["slot_n_cavs"] = np.array([r.n_cavs for r in recs], np.int64)
        keys = self._stats_keys
        table = np.array([[d.get(k, 0) for k in keys] for d in (r.stats_delta for r in recs)], np.float64)
        for j, key in enumerate(keys):
            out[schemas.STATS_PREFIX + key] = table[:, j]
        self._write_proto("/safety/metrics", t_ns, out)

        out = dict(base)
        for group, attr in (("request", "request_cav_rows"), ("delivered", "delivered_cav_rows"),
                            ("failed", "failed_cav_rows")):
            arrays = [getattr(r, attr) for r in recs]
            out[f"{group}_sub_slot"] = np.repeat(sub, [a.size for a in arrays])
            out[f"{group}_cav"] = idx.take(cat(arrays))
        out["request_target"] = idx.take(cat([r.request_target_rows for r in recs]))
        self._write_proto("/agents/requests", t_ns, out)

        if self.radio_mode != "none":
            radio = [r for k, r in pending if k % self.decimation == 0]
            if radio:
                self._write_radio(radio, idx, t_ns, base, sub.dtype)

    _PAIR_FIELDS = ("pair_rsu", "n_ru", "beam_gain_w", "crb_theta_rad2", "crb_d_m2", "crb_vr_m2ps2", "detected",
                    "d_hat_m", "theta_hat_rad", "vr_hat_mps", "snr_echo_tot", "pair_veh")
    _VEHICLE_FIELDS = ("rate_bps", "est_valid", "est_xy_m", "est_cov_xy_m2", "sinr", "coherent")
    _get_pair = operator.attrgetter(*_PAIR_FIELDS)
    _get_vehicle = operator.attrgetter(*_VEHICLE_FIELDS)

    def _write_radio(self, recs: list, idx: np.ndarray, t_ns: int, base: dict, sub_dtype: np.dtype) -> None:
        """/radio/allocation and /radio/slot of the recorded short-term slots ``recs`` (vectorised over them).

        Columns are handed to the encoder as lists of per-slot arrays; it concatenates them into the wire dtype.
        """
        cat = np.concatenate
        sub = np.array([r.slot_index for r in recs], sub_dtype)
        outs = [r.outcome for r in recs]
        allocs = [r.allocation for r in recs]
        pair = dict(zip(self._PAIR_FIELDS, map(list, zip(*map(self._get_pair, outs)))))
        veh = dict(zip(self._VEHICLE_FIELDS, map(list, zip(*map(self._get_vehicle, outs)))))
        veh_rows = [r.veh_rows for r in recs]
        n_veh = np.array([v.size for v in veh_rows], np.int64)
        offset = np.cumsum(n_veh) - n_veh
        vehicles = idx.take(cat(veh_rows))
        entries = [a.entries for a in allocs]
        n_entry = [e[0].size for e in entries]
        entry_row = cat([e[1] for e in entries]) + np.repeat(offset, n_entry)
        entry_ru = cat([e[0] for e in entries])
        v_sub = np.repeat(sub, n_veh)
        clusters = [a.clusters for a in allocs]
        n_ru = allocs[0].rho.shape[1]
        c_size = clusters[0].shape[1]
        self._write_proto("/radio/allocation", t_ns, {
            **base, "n_ru": n_ru, "cluster_size": c_size, "vehicle_sub_slot": v_sub, "vehicle": vehicles,
            "vehicle_n_ru": np.bincount(entry_row, minlength=vehicles.size),
            "cluster_sub_slot": np.repeat(v_sub, c_size), "cluster_vehicle": np.repeat(vehicles, c_size),
            "cluster_rsu": cat(clusters)})
        est = cat(veh["est_xy_m"])
        cov = cat(veh["est_cov_xy_m2"])
        sinr = cat(veh["sinr"]).ravel().take(entry_row * n_ru + entry_ru)
        n_pair = [p.size for p in pair["pair_rsu"]]
        values = {
            **base, "slot_sub_slot": sub, "slot_coherent": np.array(veh["coherent"], bool),
            "vehicle_sub_slot": v_sub, "vehicle": vehicles, "rate_bps": veh["rate_bps"],
            "est_valid": veh["est_valid"], "est_x_m": est[:, 0], "est_y_m": est[:, 1],
            "est_var_x_m2": cov[:, 0, 0], "est_cov_xy_m2": cov[:, 0, 1], "est_var_y_m2": cov[:, 1, 1],
            "entry_sub_slot": np.repeat(sub, n_entry), "entry_vehicle": vehicles.take(entry_row),
            "entry_ru": entry_ru, "entry_sinr_db": _db(sinr), "pair_sub_slot": np.repeat(sub, n_pair),
            "pair_vehicle": vehicles.take(cat(pair["pair_veh"]) + np.repeat(offset, n_pair)),
            "pair_snr_echo_db": _db(cat(pair["snr_echo_tot"])), "pair_n_ru": pair["n_ru"],
            **{f"pair_{k.removeprefix('pair_')}": pair[k] for k in self._PAIR_FIELDS[:-2] if k != "n_ru"}}
        if self.radio_mode == "all":
            shapes = [o.d_m.shape for o in outs]
            va = np.split(vehicles, np.cumsum(n_veh)[:-1])
            values.update(
                geom_sub_slot=np.repeat(sub, [a * b for a, b in shapes]),
                geom_rsu=[np.repeat(np.arange(a), b) for a, b in shapes],
                geom_vehicle=[np.tile(v, a) for v, (a, _) in zip(va, shapes)],
                geom_d_m=[o.d_m.ravel() for o in outs], geom_u=[o.u.ravel() for o in outs],
                geom_vr_mps=[o.v_r_mps.ravel() for o in outs])
        self._write_proto("/radio/slot", t_ns, values)

    # ------------------------------------------------------------------------------------------ registries
    def _register(self, record, idx: np.ndarray, t_ns: int) -> None:  # noqa: ANN001
        """Registry rows for the indices handed out in this slot, and for earlier unknown ones now in the snapshot.

        The co-simulation may register a vehicle it never saw in a snapshot (one that arrived during the step
        before the first slot); it gets role "?" and, should it appear later, a second row with its role.
        """
        snap = record.snapshot
        if not record.new_vehicles and not np.isin(idx, np.fromiter(self._unknown, np.int64)).any():
            return
        row_of = {i: r for r, i in enumerate(idx.tolist())}
        arrived = set(snap.events.arrived)
        rows = []
        for index, vid in record.new_vehicles:
            index = int(index)
            self._registry[vid] = index
            r = row_of.get(index)
            if r is None:
                rows.append((index, vid, "?", "", None))
                if vid not in arrived:
                    self._unknown[index] = vid
            else:
                rows.append(_registry_row(snap, index, vid, r))
        for index in [i for i in self._unknown if i in row_of]:
            rows.append(_registry_row(snap, index, self._unknown.pop(index), row_of[index]))
        self._registry_rows.update((row[0], row) for row in rows)
        self._write_registry(t_ns, record.time_s, rows, full=False)

    def _lane_indices(self, lane_id: np.ndarray, t_ns: int, time_s: float) -> np.ndarray:
        lanes = self._lanes
        ids = lane_id.tolist()
        try:
            return np.array(list(map(lanes.__getitem__, ids)), np.int64)
        except KeyError:
            new = [x for x in dict.fromkeys(ids) if x not in lanes]
            start = len(lanes)
            lanes.update((x, start + i) for i, x in enumerate(new))
            self._write_json("/traffic/lanes", t_ns, {"time_s": time_s, "full": False,
                                                      "index": list(range(start, start + len(new))),
                                                      "lane_id": new})
            return np.fromiter((lanes[x] for x in ids), np.int64, len(ids))

    # ------------------------------------------------------------------------------------------ flush, segments
    def _maybe_flush_or_rotate(self, t_ns: int) -> None:
        if self._segment_start_ns is None:
            self._segment_start_ns = t_ns
        elif self._segment_ns is not None and t_ns - self._segment_start_ns >= self._segment_ns - 1000:
            assert self._file is not None
            self._file.close()
            self._open_file()
            self._segment_start_ns = t_ns
            self._last_flush_ns = None
        if self._last_flush_ns is None or t_ns - self._last_flush_ns >= self._flush_ns - 1000:
            assert self._file is not None
            self._file.flush()
            self._last_flush_ns = t_ns

    def flush(self) -> None:
        if self._file is not None and not self.closed:
            self._file.flush()

    # ------------------------------------------------------------------------------------------ closing
    def close(self, metrics: dict | None = None) -> list[Path]:
        """Write the pending short-term slots, finish the current file (with ``metrics`` stored as metadata
        ``metrics``) and rename it; idempotent."""
        if self.closed:
            return self.paths
        with _Deferred():
            self.closed = True
            atexit.unregister(self._close_at_exit)
            if self._file is not None:
                try:
                    with np.errstate(all="ignore"):
                        self._write_short_slots()
                    if metrics:
                        self._file.metadata("metrics", json_values(metrics))
                finally:
                    self._file.close()
        return self.paths

    def _close_at_exit(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001  (last resort at interpreter exit; nothing left to report to)
            pass

    def __enter__(self) -> Recorder:
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._old_sigterm = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.close()
        finally:
            if self._old_sigterm is not None:
                signal.signal(signal.SIGTERM, self._old_sigterm)
                self._old_sigterm = None


def _sigterm_as_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def open_recorder(out_dir: Path, run, manifest: dict) -> Recorder:  # noqa: ANN001  (runner.PreparedRun)
    """The recorder of a prepared run (``runner.execute`` calls this, then ``close(metrics)``)."""
    return Recorder(Path(out_dir), run.config, manifest, run.long_slot_s)


__all__ = ["Recorder", "open_recorder"]
