"""Reading a run's log: :class:`RunLog` (issue 5).

``RunLog(path)`` accepts a run directory, a ``run.mcap``, the first segment ``run-0001.mcap`` (the other
segments are found next to it), or any single ``.mcap``/``.part`` file. Complete files are read through their
index (the official ``mcap`` reader). A file without a valid summary — a crashed run's ``.part``, a file cut
short — is read by *scanning*: records in file order until the first broken one, which keeps every complete
chunk (research note §3). ``recovered_by_scan`` says that this happened, and ``warnings`` says where the scan
stopped.

``columns(topic)`` returns NumPy columns: per-message scalars as (M,) arrays, the MCAP log time as
``log_time_s`` (M,), and each column group (see ``schemas.py``) concatenated over the messages, with
``<group>.msg`` (the message each row belongs to) and ``<group>.log_time_s``; rows of short-term slots (a
``<group>_sub_slot`` column) also get their own time ``<group>.time_s`` = time_s + t·short_slot_s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from google.protobuf.descriptor import FieldDescriptor
from mcap.reader import make_reader
from mcap.records import Channel, Header, Message, MessageIndex, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory

from isac_cosim.errors import UserError
from isac_cosim.recording.mcapfile import PART_SUFFIX, RUN_STEM, segment_name, unflatten

MAGIC = b"\x89MCAP0\r\n"
NS = 1e9
LIBRARY_PREFIX = "isac-cosim/"


class LogError(UserError):
    """A log file is missing, not MCAP, not written by isac-cosim, or unreadable (one-line message)."""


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
    if _segment_number(p.name) == 1:
        return _segments(p.parent)
    return [p]


def _segment_number(name: str) -> int | None:
    base = name.removesuffix(PART_SUFFIX)
    stem = f"{RUN_STEM}-"
    if base.startswith(stem) and base.endswith(".mcap") and base[len(stem):-5].isdigit():
        return int(base[len(stem):-5])
    return None


def _segments(folder: Path) -> list[Path]:
    found: dict[int, Path] = {}
    for p in folder.iterdir():
        n = _segment_number(p.name)
        if n is not None and p.is_file() and (n not in found or not p.name.endswith(PART_SUFFIX)):
            found[n] = p
    return [found[n] for n in sorted(found)]


@dataclass
class ChannelInfo:
    """One channel of the log (over all its files)."""

    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    groups: dict[str, list[str]] = field(default_factory=dict)

    @property
    def start_s(self) -> float | None:
        return None if self.start_ns is None else self.start_ns / NS

    @property
    def end_s(self) -> float | None:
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
        self.times: dict[int, tuple[int, int]] = {}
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
        return self.header.library if self.header is not None else ""

    def _open_indexed(self) -> bool:
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f)
                self.header = reader.get_header()
                summary = reader.get_summary()
                if summary is None or summary.statistics is None:
                    return False
                self.schemas = dict(summary.schemas)
                self.channels = dict(summary.channels)
                stats = summary.statistics
                self.counts = dict(stats.channel_message_counts)
                self.chunk_count = stats.chunk_count
                self._channel_times(f, summary)
                self.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        except Exception:  # noqa: BLE001  (any failure of the footer/summary path means: scan instead)
            return False
        return True

    def topics(self) -> set[str]:
        return {c.topic for c in self.channels.values()}

    def _channel_times(self, stream: Any, summary: Any) -> None:
        """First/last log time per channel from the message indexes (no message data is read)."""
        for ci in summary.chunk_indexes:
            if not ci.message_index_offsets:
                continue
            stream.seek(min(ci.message_index_offsets.values()))
            remaining = ci.message_index_length
            records = StreamReader(stream, skip_magic=True).records
            while remaining > 0:
                start = stream.tell()
                rec = next(records)
                remaining -= stream.tell() - start
                if isinstance(rec, MessageIndex) and rec.records:
                    ts = [t for t, _ in rec.records]
                    lo, hi = min(ts), max(ts)
                    old = self.times.get(rec.channel_id)
                    self.times[rec.channel_id] = (lo, hi) if old is None else (min(old[0], lo), max(old[1], hi))

    def records(self) -> Iterator[Any]:
        """Every record in file order (chunks opened), stopping quietly at the first broken one."""
        with open(self.path, "rb") as f:
            reader = StreamReader(f, skip_magic=False, record_size_limit=max(self.size, 1 << 16))
            it = reader.records
            while True:
                try:
                    rec = next(it)
                except StopIteration:
                    return
                except Exception as exc:  # noqa: BLE001  (a torn or corrupt tail ends the scan)
                    self.scan_error = _describe(exc)
                    return
                self.scanned_bytes = f.tell()
                yield rec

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
                old = self.times.get(cid)
                t = rec.log_time
                self.times[cid] = (t, t) if old is None else (min(old[0], t), max(old[1], t))
            elif isinstance(rec, Metadata):
                self.metadata[rec.name] = dict(rec.metadata)
        if self.header is None:
            raise LogError(f"{self.path}: truncated before the MCAP header; nothing to read")

    def iter_messages(self, topics: set[str] | None = None, start_ns: int | None = None,
                      end_ns: int | None = None) -> Iterator[tuple[Schema | None, Channel, Message]]:
        """Messages of ``topics`` with start_ns ≤ log time < end_ns: log-time order if indexed, else file order."""
        if self.indexed:
            with open(self.path, "rb") as f:
                reader = make_reader(f)
                yield from reader.iter_messages(topics=sorted(topics) if topics else None, log_time_order=True,
                                                starting_at=start_ns, ending_before=end_ns)
            return
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        for rec in self.records():
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Message):
                ch = channels.get(rec.channel_id)
                if ch is None or (topics and ch.topic not in topics):
                    continue
                if (start_ns is not None and rec.log_time < start_ns) or (end_ns is not None
                                                                          and rec.log_time >= end_ns):
                    continue
                yield schemas.get(ch.schema_id), ch, rec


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
        self._decoders: dict[tuple[int, int], Any] = {}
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
                if cid in f.times:
                    lo, hi = f.times[cid]
                    info.start_ns = lo if info.start_ns is None else min(info.start_ns, lo)
                    info.end_ns = hi if info.end_ns is None else max(info.end_ns, hi)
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
        for _, ch, msg, decoded in self._decoded(topic, start_s, end_s):
            yield msg.log_time / NS, decoded

    def _decoded(self, topic: str, start_s: float | None, end_s: float | None) -> Iterator[tuple]:
        if topic not in self.channels:
            known = ", ".join(sorted(self.channels))
            raise LogError(f"{self.path}: no channel {topic!r} (channels: {known})")
        start_ns = None if start_s is None else int(round(start_s * NS))
        end_ns = None if end_s is None else int(round(end_s * NS))
        for k, f in enumerate(self.files):
            for schema, ch, msg in f.iter_messages({topic}, start_ns, end_ns):
                yield schema, ch, msg, self._decode(k, schema, ch, msg)

    def _decode(self, file_index: int, schema: Schema | None, ch: Channel, msg: Message) -> Any:
        if ch.message_encoding == "json":
            return json.loads(msg.data)
        key = (file_index, ch.id)
        dec = self._decoders.get(key)
        if dec is None:
            dec = DecoderFactory().decoder_for(ch.message_encoding, schema)
            if dec is None:
                raise LogError(f"{self.files[file_index].path}: cannot decode {ch.topic!r} "
                               f"(encoding {ch.message_encoding!r})")
            self._decoders[key] = dec
        return dec(msg.data)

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
        for _, ch, msg, decoded in self._decoded(topic, start_s, end_s):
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


__all__ = ["ChannelInfo", "LogError", "LogFile", "RunLog", "log_files"]
