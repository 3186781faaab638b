"""Reading a run's log: :class:`RunLog` (issue 5), on the ``mcap`` library's readers and decoder factories.

``RunLog(path)`` accepts a run directory, a ``run.mcap``, the first segment ``run-0001.mcap`` (the other
segments are found next to it), or any single ``.mcap``/``.part`` file. Complete files are read through their
index (mcap's ``SeekingReader``). A file without a valid summary — a crashed run's ``.part``, a file cut
short — is read by *scanning* (mcap's ``StreamReader`` / ``NonSeekingReader`` in file order) until the first
broken record, which keeps every complete chunk (research note mcap-logging-study §3). ``recovered_by_scan``
says that this happened, and ``warnings`` says where the scan stopped. Messages are decoded by the library's
decoder factories: ``mcap_protobuf``'s for protobuf channels, :class:`JsonDecoderFactory` for JSON ones.

``columns(topic)`` returns NumPy columns: per-message scalars as (M,) arrays, the MCAP log time as
``log_time_s`` (M,), and each column group (see ``schemas.py``) concatenated over the messages, with
``<group>.msg`` (the message each row belongs to) and ``<group>.log_time_s``; rows of short-term slots (a
``<group>_sub_slot`` column) also get their own time ``<group>.time_s`` = time_s + t·short_slot_s.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import DecodeError
from mcap.decoder import DecoderFactory
from mcap.exceptions import DecoderNotFoundError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

from isac_cosim.errors import UserError
from isac_cosim.recording.jsontext import unflatten
from isac_cosim.recording.mcapfile import PART_SUFFIX, RUN_STEM, segment_name, segment_number

MAGIC = b"\x89MCAP0\r\n"
NS = 1e9
LIBRARY_PREFIX = "isac-cosim/"


class LogError(UserError):
    """A log file is missing, not MCAP, not written by isac-cosim, or unreadable (one-line message)."""


class JsonDecoderFactory(DecoderFactory):
    """Decodes messages of encoding ``json`` (the log's low-rate channels) to Python objects."""

    def decoder_for(self, message_encoding: str, schema: Schema | None) -> Callable[[bytes], Any] | None:
        """``json.loads`` for messages of encoding ``json`` (any schema); None for the others (another factory
        decodes them)."""
        return json.loads if message_encoding == "json" else None


def decoder_factories() -> list[DecoderFactory]:
    """Fresh factories for one reader (mcap_protobuf's caches message classes by schema id, which is per file)."""
    return [ProtobufDecoderFactory(), JsonDecoderFactory()]


DECODE_ERRORS = (DecodeError, json.JSONDecodeError, DecoderNotFoundError)
"""Errors of a message's content (not of the file's structure): raised, never taken for the end of a scan."""


# ---------------------------------------------------------------------------------------------- files
def log_files(path: str | Path) -> list[Path]:
    """The files of a log: a run directory, ``run.mcap``, the first segment (and its siblings), or one file."""
    p = Path(path)
    if p.is_dir():
        for name in (segment_name(None), segment_name(None) + PART_SUFFIX):
            if (p / name).is_file():
                return [p / name]
        segs = _segments(p)
        if segs:
            return segs
        raise LogError(f"{p}: no {segment_name(None)} or {RUN_STEM}-0001.mcap in this directory")
    if not p.exists():
        part = p.with_name(p.name + PART_SUFFIX)
        hint = f" (a crashed run left {part.name}: read it directly or run `isac-cosim log recover`)" \
            if part.is_file() else ""
        raise LogError(f"{p}: no such file{hint}")
    if not p.is_file():
        raise LogError(f"{p}: not a regular file")
    if segment_number(p.name) == 1:
        return _segments(p.parent)
    return [p]


def _segments(folder: Path) -> list[Path]:
    found: dict[int, Path] = {}
    for p in folder.iterdir():
        n = segment_number(p.name)
        if n is not None and p.is_file() and (n not in found or not p.name.endswith(PART_SUFFIX)):
            found[n] = p
    return [found[n] for n in sorted(found)]


@dataclass
class ChannelInfo:
    """One channel of the log (over all its files). Its first and last log time are looked up on first use."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    message_count: int = 0
    groups: dict[str, list[str]] = field(default_factory=dict)
    occurrences: list[tuple[LogFile, int]] = field(default_factory=list, repr=False, compare=False)
    """(file, channel id) of every file that has the channel."""

    @cached_property
    def span_ns(self) -> tuple[int, int] | None:
        """(first, last) log time [ns] of the channel's messages, None if it has none."""
        spans = [f.times[cid] for f, cid in self.occurrences if cid in f.times]
        return (min(a for a, _ in spans), max(b for _, b in spans)) if spans else None

    @property
    def start_ns(self) -> int | None:
        """The log time of the channel's first message [ns], None if it has none."""
        return None if self.span_ns is None else self.span_ns[0]

    @property
    def end_ns(self) -> int | None:
        """The log time of the channel's last message [ns], None if it has none."""
        return None if self.span_ns is None else self.span_ns[1]

    @property
    def start_s(self) -> float | None:
        """The log time of the channel's first message [s] (simulated time), None if it has none."""
        return None if self.start_ns is None else self.start_ns / NS

    @property
    def end_s(self) -> float | None:
        """The log time of the channel's last message [s] (simulated time), None if it has none."""
        return None if self.end_ns is None else self.end_ns / NS


class LogFile:
    """One MCAP file: its header, channels, counts and metadata, read through the index or by scanning."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.size = self.path.stat().st_size
        with open(self.path, "rb") as f:
            head = f.read(len(MAGIC))
        if head != MAGIC:
            what = "an empty file" if not head else "not an MCAP file (bad magic bytes)"
            raise LogError(f"{self.path}: {what}")
        self.header: Header | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self._scanned_times: dict[int, tuple[int, int]] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.chunk_count = 0
        self.scan_error: str | None = None
        self.scanned_bytes = 0
        self.indexed = self._open_indexed()
        if not self.indexed:
            self._scan_summary()

    @property
    def complete(self) -> bool:
        """Finished cleanly: a valid summary, and not a ``.part`` file."""
        return self.indexed and not self.path.name.endswith(PART_SUFFIX)

    @property
    def library(self) -> str:
        """The writer named in the MCAP header (``isac-cosim/<version>`` for the project's logs); '' without one."""
        return self.header.library if self.header is not None else ""

    def topics(self) -> set[str]:
        """The topics of the file's channels."""
        return {c.topic for c in self.channels.values()}

    def _open_indexed(self) -> bool:
        """Header, summary and metadata through the index (footer and summary section); False if there is none."""
        try:
            with open(self.path, "rb") as f:
                reader = SeekingReader(f)
                header = reader.get_header()
                summary = reader.get_summary()
                if summary is None or summary.statistics is None:
                    return False
                self.header = header
                self.schemas = dict(summary.schemas)
                self.channels = dict(summary.channels)
                stats = summary.statistics
                self.counts = dict(stats.channel_message_counts)
                self.chunk_count = stats.chunk_count
                self.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        except Exception:
            self.header, self.schemas, self.channels, self.counts, self.metadata = None, {}, {}, {}, {}
            return False
        return True

    @cached_property
    def times(self) -> dict[int, tuple[int, int]]:
        """(first, last) log time [ns] per channel id with messages. Indexed files: the first and the last message
        of each channel, through the chunk index (two chunks read per channel); scanned files: seen in the scan."""
        if not self.indexed:
            return self._scanned_times
        out: dict[int, tuple[int, int]] = {}
        with open(self.path, "rb") as f:
            reader = SeekingReader(f)
            for cid, ch in self.channels.items():
                if self.counts.get(cid):
                    first = next(reader.iter_messages(topics=[ch.topic]))[2].log_time
                    last = next(reader.iter_messages(topics=[ch.topic], reverse=True))[2].log_time
                    out[cid] = (first, last)
        return out

    def _record_size_limit(self) -> int:
        """No record of this file can be longer than the file: a torn length field then ends the scan at once."""
        return max(self.size, 1 << 16)

    def _until_broken(self, items: Iterator[Any], stream: Any = None) -> Iterator[Any]:
        """``items`` until the first one that cannot be read (the scan stops there and notes why).

        Errors of a message's content (:data:`DECODE_ERRORS`) are raised: the file's structure is intact there.
        """
        while True:
            try:
                item = next(items)
            except StopIteration:
                return
            except DECODE_ERRORS:
                raise
            except Exception as exc:
                self.scan_error = _describe(exc)
                return
            if stream is not None:
                self.scanned_bytes = stream.tell()
            yield item

    def records(self) -> Iterator[Any]:
        """Every record in file order (chunks opened, CRCs checked), stopping quietly at the first broken one."""
        with open(self.path, "rb") as f:
            reader = StreamReader(f, skip_magic=False, validate_crcs=True,
                                  record_size_limit=self._record_size_limit())
            yield from self._until_broken(iter(reader.records), f)

    def _scan_summary(self) -> None:
        for rec in self.records():
            if isinstance(rec, Header):
                self.header = rec
            elif isinstance(rec, Schema):
                self.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                self.channels[rec.id] = rec
            elif isinstance(rec, Message):
                cid = rec.channel_id
                self.counts[cid] = self.counts.get(cid, 0) + 1
                old = self._scanned_times.get(cid)
                t = rec.log_time
                self._scanned_times[cid] = (t, t) if old is None else (min(old[0], t), max(old[1], t))
            elif isinstance(rec, Metadata):
                self.metadata[rec.name] = dict(rec.metadata)
        if self.header is None:
            raise LogError(f"{self.path}: truncated before the MCAP header; nothing to read")

    def iter_decoded(self, topics: set[str] | None = None, start_ns: int | None = None, end_ns: int | None = None
                     ) -> Iterator[tuple[Schema | None, Channel, Message, Any]]:
        """Decoded messages of ``topics`` with start_ns ≤ log time < end_ns: in log-time order through the index,
        else in file order by scanning up to the first broken record."""
        window: dict[str, Any] = {"topics": sorted(topics) if topics else None, "starting_at": start_ns,
                                  "ending_before": end_ns}
        with open(self.path, "rb") as f:
            if self.indexed:
                reader = SeekingReader(f, decoder_factories=decoder_factories())
                yield from reader.iter_decoded_messages(log_time_order=True, **window)
                return
            scan = NonSeekingReader(f, validate_crcs=True, decoder_factories=decoder_factories(),
                                    record_size_limit=self._record_size_limit())
            yield from self._until_broken(iter(scan.iter_decoded_messages(log_time_order=False, **window)))


def _describe(exc: Exception) -> str:
    text = str(exc).strip() or type(exc).__name__
    return f"{type(exc).__name__}: {text}" if type(exc).__name__ not in text else text


# ---------------------------------------------------------------------------------------------- the log
class RunLog:
    """A run's log (one file or the segments of a run); see the module docstring.

    ``require``: ``"run"`` (default) raises :class:`LogError` unless every file is an isac-cosim run log (header
    library ``isac-cosim/…`` and a ``/safety/metrics`` channel); ``"isac"`` accepts any file isac-cosim wrote (also
    a Foxglove view); ``None`` accepts any MCAP file.
    """

    def __init__(self, path: str | Path, require: str | None = "run") -> None:
        self.path = Path(path)
        self.files = [LogFile(p) for p in log_files(path)]
        for f in self.files:
            if require is None:
                continue
            if not f.library.startswith(LIBRARY_PREFIX):
                raise LogError(f"{f.path}: not an isac-cosim log (written by {f.library or 'an unknown writer'!r})")
            if require == "run" and "/safety/metrics" not in f.topics():
                if "view" in f.metadata:
                    raise LogError(f"{f.path}: a Foxglove view written by isac-cosim, not a run log")
                raise LogError(f"{f.path}: an isac-cosim log cut before its channels were written; nothing to read")
        self.channels = self._channels()
        self.metadata = self._metadata()

    # ------------------------------------------------------------------------------------------ status
    @property
    def complete(self) -> bool:
        """Every file finished cleanly (indexed, renamed from ``.part``)."""
        return all(f.complete for f in self.files)

    @property
    def recovered_by_scan(self) -> bool:
        """At least one file had no valid index and was read by scanning."""
        return any(not f.indexed for f in self.files)

    @property
    def warnings(self) -> list[str]:
        """One line per file that is not complete: read by scanning (what was kept and why it stopped), or indexed
        but still named ``.part``."""
        out = []
        for f in self.files:
            if not f.indexed:
                where = f"; kept bytes 0…{f.scanned_bytes} of {f.size}" if f.scan_error else ""
                why = f" ({f.scan_error})" if f.scan_error else ""
                out.append(f"{f.path}: incomplete log (no valid summary), read by scanning: every complete chunk "
                           f"is kept{where}{why}")
            elif not f.complete:
                out.append(f"{f.path}: indexed but still named .part (the run did not rename it)")
        return out

    @property
    def time_range_s(self) -> tuple[float, float] | None:
        """(first, last) log time over every channel [s] (simulated time), None when the log has no messages."""
        starts = [c.start_ns for c in self.channels.values() if c.start_ns is not None]
        ends = [c.end_ns for c in self.channels.values() if c.end_ns is not None]
        return (min(starts) / NS, max(ends) / NS) if starts else None

    def _channels(self) -> dict[str, ChannelInfo]:
        out: dict[str, ChannelInfo] = {}
        for f in self.files:
            for cid, ch in f.channels.items():
                sch = f.schemas.get(ch.schema_id)
                info = out.get(ch.topic)
                if info is None:
                    try:
                        groups = json.loads(ch.metadata.get("groups", "{}"))
                    except ValueError:
                        groups = {}
                    info = out[ch.topic] = ChannelInfo(ch.topic, ch.message_encoding,
                                                       sch.name if sch else "", sch.encoding if sch else "",
                                                       groups=groups if isinstance(groups, dict) else {})
                info.message_count += f.counts.get(cid, 0)
                info.occurrences.append((f, cid))
        return out

    def _metadata(self) -> dict[str, dict]:
        """``config`` (nested), ``manifest`` and ``metrics`` (JSON values parsed), others as stored."""
        raw: dict[str, dict[str, str]] = {}
        for f in self.files:
            for name, data in f.metadata.items():
                if name not in raw or name == "metrics":
                    raw[name] = data
        out: dict[str, dict] = {}
        for name, data in raw.items():
            if name == "config":
                out[name] = unflatten(data)
            elif name in ("manifest", "metrics"):
                out[name] = {k: _json_or_text(v) for k, v in data.items()}
            else:
                out[name] = dict(data)
        return out

    # ------------------------------------------------------------------------------------------ messages
    def messages(self, topic: str, start_s: float | None = None, end_s: float | None = None
                 ) -> Iterator[tuple[float, Any]]:
        """(log time [s], decoded message) of one channel: protobuf messages, or dicts for JSON channels."""
        for _, _, msg, decoded in self._decoded(topic, start_s, end_s):
            yield msg.log_time / NS, decoded

    def _decoded(self, topic: str, start_s: float | None, end_s: float | None) -> Iterator[tuple]:
        if topic not in self.channels:
            known = ", ".join(sorted(self.channels))
            raise LogError(f"{self.path}: no channel {topic!r} (channels: {known})")
        start_ns = None if start_s is None else int(round(start_s * NS))
        end_ns = None if end_s is None else int(round(end_s * NS))
        for f in self.files:
            if topic in f.topics():
                yield from f.iter_decoded({topic}, start_ns, end_ns)

    def columns(self, topic: str, start_s: float | None = None, end_s: float | None = None
                ) -> dict[str, np.ndarray]:
        """NumPy columns of one channel in the window start_s ≤ t < end_s (see the module docstring)."""
        info = self.channels.get(topic)
        groups = dict(info.groups) if info else {}
        in_group = {c: g for g, cols in groups.items() for c in cols}
        times: list[int] = []
        scalars: dict[str, list] = {}
        cols: dict[str, list] = {}
        lengths: dict[str, list[int]] = {g: [] for g in groups}
        dtypes: dict[str, Any] = {}
        for _, _, msg, decoded in self._decoded(topic, start_s, end_s):
            times.append(msg.log_time)
            row = _as_row(decoded, dtypes)
            seen: set[str] = set()
            for name, value in row.items():
                if isinstance(value, np.ndarray):
                    g = in_group.get(name)
                    if g is None:
                        g = in_group[name] = name
                        groups[name] = [name]
                        lengths[name] = [0] * (len(times) - 1)
                    cols.setdefault(name, []).append(value)
                    if g not in seen:
                        lengths[g].append(value.size)
                        seen.add(g)
                else:
                    scalars.setdefault(name, []).append(value)
            for g in groups:
                if g not in seen:
                    lengths[g].append(0)
        n = len(times)
        t = np.asarray(times, np.int64) / NS
        out: dict[str, np.ndarray] = {"log_time_s": t}
        for name, vals in scalars.items():
            out[name] = _stack_scalars(vals, n)
        step = out.get("short_slot_s")
        for g, names in groups.items():
            ln = np.asarray(lengths.get(g, [0] * n), np.int64)
            msg_of = np.repeat(np.arange(n), ln)
            out[f"{g}.msg"] = msg_of
            out[f"{g}.log_time_s"] = t[msg_of]
            for name in names:
                parts = [p for p in cols.get(name, []) if p.size]
                if sum(p.size for p in parts) != ln.sum():
                    raise LogError(f"{self.path}: {topic}: column {name!r} does not match its group {g!r}")
                out[name] = np.concatenate(parts) if parts else np.zeros(0, dtypes.get(name, np.float64))
            sub = out.get(f"{g}_sub_slot")
            if sub is not None and step is not None and "time_s" in out:
                out[f"{g}.time_s"] = out["time_s"][msg_of] + sub * step[msg_of]
        return out


def _json_or_text(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return text


_PB_DTYPES = {
    FieldDescriptor.TYPE_DOUBLE: np.float64, FieldDescriptor.TYPE_FLOAT: np.float32,
    FieldDescriptor.TYPE_BOOL: np.bool_, FieldDescriptor.TYPE_STRING: object, FieldDescriptor.TYPE_BYTES: object,
}


def _as_row(decoded: Any, dtypes: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten one decoded message: repeated fields → arrays, nested messages → dotted scalars."""
    if isinstance(decoded, dict):
        row: dict[str, Any] = {}
        for k, v in decoded.items():
            if isinstance(v, list):
                arr = np.asarray(v) if all(not isinstance(x, (dict, list)) for x in v) else np.asarray(
                    [json.dumps(x) for x in v], dtype=object)
                row[prefix + k] = arr if arr.ndim == 1 else np.asarray([json.dumps(x) for x in v], dtype=object)
            elif isinstance(v, dict):
                row.update(_as_row(v, dtypes, f"{prefix}{k}."))
            else:
                row[prefix + k] = v
        return row
    row = {}
    for fd in decoded.DESCRIPTOR.fields:
        name = prefix + fd.name
        value = getattr(decoded, fd.name)
        if fd.is_repeated:
            if fd.type == FieldDescriptor.TYPE_MESSAGE:
                row[name] = np.asarray([m.SerializeToString() for m in value], dtype=object)
            else:
                dtype = _PB_DTYPES.get(fd.type, np.int64)
                dtypes[name] = dtype
                row[name] = np.array(value, dtype=dtype) if len(value) else np.zeros(0, dtype)
        elif fd.type == FieldDescriptor.TYPE_MESSAGE:
            row.update(_as_row(value, dtypes, name + "."))
        else:
            row[name] = value
    return row


def _stack_scalars(values: list, n: int) -> np.ndarray:
    if len(values) != n:
        return np.asarray(values + [None] * (n - len(values)), dtype=object)
    try:
        arr = np.asarray(values)
    except (ValueError, TypeError):
        return np.asarray(values, dtype=object)
    return arr if arr.dtype != object or not values else np.asarray(values, dtype=object)


__all__ = ["ChannelInfo", "JsonDecoderFactory", "LogError", "LogFile", "RunLog", "decoder_factories", "log_files"]
