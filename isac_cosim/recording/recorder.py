"""The MCAP recorder: an observer of :class:`isac_cosim.sim.loop.CoSimulation` (issue 5).

:class:`Recorder` composes a :class:`~isac_cosim.recording.segments.SegmentedWriter` (files, segments, flushing)
with one encoder per channel (:mod:`~isac_cosim.recording.encoders`). Per long-term slot it writes
``/traffic/vehicles``, ``/perception/estimates``, ``/voi/scores``, ``/agents/actions`` and, when something
changed, ``/vehicles/registry``, ``/traffic/lanes`` and ``/events``. The T short-term slots of a long-term slot
go into one message per stream, written when the long-term slot ends (rows of all T slots concatenated, each
tagged with its slot t): ``/safety/metrics``, ``/agents/requests`` and, unless ``recording.radio`` is ``none``,
``/radio/slot`` and ``/radio/allocation`` for every ``radio_decimation``-th short-term slot. Per-column costs
are thus paid once per long-term slot, not T times (measured: the per-short-slot layout cost 3× more). Log
time = simulated time in ns of the long-term slot's start.

The recorder keeps references to the T :class:`~isac_cosim.sim.records.ShortSlotRecord` of the current long-term
slot until it ends, so the co-simulation must not modify arrays it has handed to observers.

Ending a recording:

* :meth:`Recorder.close` (``metrics`` stored as metadata): writes the pending short-term slots, finishes the
  current file (summary, index, fsync) and renames it from ``.part``. Idempotent; also runs at interpreter exit
  (atexit) for a log nobody closed.
* :meth:`Recorder.abort`: stops without finishing; the current file stays ``run.mcap.part`` (everything written
  so far is on disk, read by scanning, ``isac-cosim log recover`` makes it a complete file).
* Used as a context manager, SIGTERM is turned into ``KeyboardInterrupt`` while the block runs; leaving the
  block normally or by ``KeyboardInterrupt``/``SystemExit`` (Ctrl-C, ``kill``) closes, an exception aborts.

SIGINT/SIGTERM are held while a slot is written (:class:`isac_cosim.signals.DeferredSignals`), so an interrupt
never tears a record. SIGKILL loses at most ``recording.flush_every_s`` simulated seconds (the open chunk).
With ``recording.segment_s`` the log is split into ``run-0001.mcap``, ``run-0002.mcap``, …, each a complete,
self-describing file (metadata, ``/config`` and the full vehicle and lane registries are repeated at its start).
"""

from __future__ import annotations

import atexit
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from isac_cosim.config import Config, RecordingConfig, to_dict
from isac_cosim.recording import schemas
from isac_cosim.recording.encoders import (
    Actions,
    Events,
    LaneRegistry,
    LeaderViews,
    LongSlot,
    RadioAllocation,
    RadioSlots,
    Requests,
    RunConfig,
    SafetySlots,
    ShortSlots,
    VehicleRegistryTopic,
    VehicleStates,
    VoIScores,
)
from isac_cosim.recording.jsontext import flatten, json_values
from isac_cosim.recording.segments import SegmentedWriter, seconds_to_ns
from isac_cosim.signals import DeferredSignals, SigtermAsInterrupt
from isac_cosim.sim.records import LongSlotRecord, ShortSlotRecord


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
        radio = self.radio_mode != "none"
        self._registry = VehicleRegistryTopic()
        self._lanes = LaneRegistry()
        self._config = RunConfig(to_dict(config), manifest, {
            "mode": self.radio_mode, "radio_decimation": self.decimation, "segment": None,
            "long_slot_s": self.long_slot_s, "short_slots": self.n_short})
        self._long_encoders = (VehicleStates(), LeaderViews(), VoIScores(), Actions(), Events(self._registry))
        self._short_encoders = (SafetySlots(), Requests()) + (
            (RadioAllocation(), RadioSlots(geometry=self.radio_mode == "all")) if radio else ())
        topics = [t for t in (*schemas.PROTOBUF_CHANNELS, *schemas.JSON_CHANNELS)
                  if radio or t not in schemas.RADIO_TOPICS]
        self._writer = SegmentedWriter(self.out_dir, topics, flush_every_s=self.settings.flush_every_s,
                                       segment_s=self.settings.segment_s, file_metadata=self._file_metadata)
        self._pending: list[tuple[int, ShortSlotRecord]] = []
        self._slot: LongSlot | None = None
        self._long = -1
        self._short = -1
        self.closed = False
        self._sigterm: SigtermAsInterrupt | None = None
        atexit.register(self._close_at_exit)

    @property
    def paths(self) -> list[Path]:
        """The log's files (``.part`` for one left unfinished by :meth:`abort`)."""
        return self._writer.paths

    def _file_metadata(self, segment: int) -> dict[str, dict[str, str]]:
        s = self.settings
        return {
            "recording": {
                "format": schemas.FORMAT_VERSION, "radio": self.radio_mode, "radio_decimation": str(self.decimation),
                "flush_every_s": repr(s.flush_every_s), "segment": str(segment),
                "segment_s": "" if s.segment_s is None else repr(s.segment_s),
                "long_slot_s": repr(self.long_slot_s), "short_slots": str(self.n_short),
                "time": "log time = simulated time in ns (SUMO clock)"},
            "config": flatten("", to_dict(self.config), {}),
            "manifest": json_values(self.manifest)}

    # ------------------------------------------------------------------------------------------ observer
    def on_long_slot(self, record: LongSlotRecord) -> None:
        """Write the pending short-term slots of the previous long-term slot, then this slot's messages (a new
        segment file starts here when due), with SIGINT/SIGTERM held so no record is torn; nothing once closed."""
        if self.closed:
            return
        with DeferredSignals(), np.errstate(all="ignore"):
            self._write_short_slots()
            self._write_long_slot(record)

    def on_short_slot(self, record: ShortSlotRecord) -> None:
        """Keep the record; the T short-term slots are written together when the long-term slot ends."""
        if not self.closed:
            self._short += 1
            self._pending.append((self._short, record))

    def _write_long_slot(self, record: LongSlotRecord) -> None:
        t_ns = seconds_to_ns(record.time_s)
        write = self._writer.write
        if self._writer.advance(t_ns):
            self._write_preamble(t_ns, record.time_s)
        self._long += 1
        lane, lanes_message = self._lanes.indices(record.snapshot.lane_id, record.time_s)
        slot = self._slot = LongSlot.of(record, self._long, t_ns, lane)
        registry_message = self._registry.update(record, slot)
        if registry_message is not None:
            write(VehicleRegistryTopic.topic, t_ns, registry_message)
        if lanes_message is not None:
            write(LaneRegistry.topic, t_ns, lanes_message)
        for encoder in self._long_encoders:
            data = encoder.encode(record, slot)
            if data is not None:
                write(encoder.topic, t_ns, data)

    def _write_preamble(self, t_ns: int, time_s: float) -> None:
        """Messages that make a file self-describing: the config and the full registries so far."""
        self._writer.write(RunConfig.topic, t_ns, self._config.encode(self._writer.segment))
        for registry in (self._registry, self._lanes):
            data = registry.full(time_s)
            if data is not None:
                self._writer.write(registry.topic, t_ns, data)

    def _write_short_slots(self) -> None:
        """Write the pending short-term slots of the current long-term slot as one message per stream."""
        pending = self._pending
        if not pending or self._slot is None:
            return
        self._pending = []
        batch = ShortSlots(self._slot, [r for _, r in pending],
                           [r for k, r in pending if k % self.decimation == 0], self.n_short,
                           self.long_slot_s / self.n_short)
        for encoder in self._short_encoders:
            data = encoder.encode(batch)
            if data is not None:
                self._writer.write(encoder.topic, self._slot.t_ns, data)

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the OS (no fsync)."""
        self._writer.flush()

    # ------------------------------------------------------------------------------------------ ending
    def close(self, metrics: dict | None = None) -> list[Path]:
        """Write the pending short-term slots, finish the current file (with ``metrics`` stored as metadata
        ``metrics``) and rename it; idempotent. Should that writing fail, the file is left unfinished
        (:meth:`abort`) and the error raised."""
        if self.closed:
            return self.paths
        with DeferredSignals():
            self.closed = True
            atexit.unregister(self._close_at_exit)
            try:
                with np.errstate(all="ignore"):
                    self._write_short_slots()
            except Exception:
                self._writer.abort()
                raise
            self._writer.close({"metrics": json_values(metrics)} if metrics else None)
        return self.paths

    def abort(self) -> list[Path]:
        """Stop without finishing: the current file stays ``.part`` (recoverable), pending slots are dropped."""
        if not self.closed:
            with DeferredSignals():
                self.closed = True
                atexit.unregister(self._close_at_exit)
                self._writer.abort()
        return self.paths

    def _close_at_exit(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    def __enter__(self) -> Recorder:
        self._sigterm = SigtermAsInterrupt().__enter__()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if exc is None or not isinstance(exc, Exception):
                self.close()
            else:
                self.abort()
        finally:
            if self._sigterm is not None:
                self._sigterm.__exit__(None, None, None)
                self._sigterm = None


def open_recorder(out_dir: Path, run: Any, manifest: dict) -> Recorder:
    """The recorder of a prepared run (``runner.execute`` calls this, then ``close(metrics)``).

    ``run``: a :class:`isac_cosim.traffic.setup.PreparedRun` (its ``config`` and ``long_slot_s``)."""
    return Recorder(Path(out_dir), run.config, manifest, run.long_slot_s)


__all__ = ["Recorder", "open_recorder"]
