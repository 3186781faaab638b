"""Log tools that replace the ``mcap`` CLI, which cannot be installed here (research note §5).

* :func:`info`: channels, message counts, time range, metadata, and whether each file is complete;
* :func:`recover`: rewrite a valid, indexed file from a truncated one (every complete chunk is kept).

Neither ever writes to its input: ``recover`` refuses an output that is the input, and an existing output
unless ``force``; it writes a temporary file next to the output and renames it when done.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema

from isac_cosim.recording.jsontext import json_values
from isac_cosim.recording.mcapfile import McapFile
from isac_cosim.recording.reader import NS, LogError, LogFile, RunLog


def info(path: str | Path) -> dict:
    """A JSON-able description of a file written by isac-cosim (a run log or a view; see :func:`format_info`)."""
    log = RunLog(path, require="isac")
    rng = log.time_range_s
    return {
        "path": str(log.path),
        "complete": log.complete,
        "recovered_by_scan": log.recovered_by_scan,
        "files": [{"path": str(f.path), "bytes": f.size, "complete": f.complete, "indexed": f.indexed,
                   "library": f.library, "chunks": f.chunk_count if f.indexed else None,
                   "scan_stopped": f.scan_error, "scanned_bytes": None if f.indexed else f.scanned_bytes,
                   "messages": sum(f.counts.values())} for f in log.files],
        "time_range_s": list(rng) if rng else None,
        "channels": [{"topic": c.topic, "messages": c.message_count, "start_s": c.start_s, "end_s": c.end_s,
                      "schema": c.schema_name, "encoding": c.message_encoding} for c in log.channels.values()],
        "metadata": sorted(log.metadata),
        "recording": log.metadata.get("recording", {}),
        "interrupted": log.metadata.get("metrics", {}).get("interrupted") if "metrics" in log.metadata else None,
        "warnings": log.warnings,
    }


def format_info(d: dict) -> str:
    """The text ``isac-cosim log info`` prints for the description ``d`` of :func:`info`: one line per file,
    the time range, the recording settings and a table of the channels."""
    lines = []
    for f in d["files"]:
        if f["complete"]:
            state = f"complete, indexed, {f['chunks']} chunks"
        elif f["indexed"]:
            state = "indexed, but still a .part file"
        else:
            state = "INCOMPLETE (no summary): read by scanning"
            if f["scan_stopped"]:
                state += f", readable up to byte {f['scanned_bytes']} ({f['scan_stopped']})"
        lines.append(f"{f['path']}: {f['bytes'] / 1e6:.2f} MB, {f['messages']} messages, {state}; "
                     f"written by {f['library'] or '?'}")
    if d["time_range_s"]:
        a, b = d["time_range_s"]
        lines.append(f"time: {a:.3f} … {b:.3f} s (simulated; log time in ns)")
    rec = d.get("recording") or {}
    if rec:
        seg = f", segments of {rec['segment_s']} s" if rec.get("segment_s") else ""
        lines.append(f"recording: radio {rec.get('radio')} (decimation {rec.get('radio_decimation')}), "
                     f"flush every {rec.get('flush_every_s')} s{seg}")
    if d["interrupted"] is not None:
        lines.append(f"run interrupted: {'yes' if d['interrupted'] else 'no'}")
    lines.append(f"metadata: {', '.join(d['metadata']) or '–'}")
    width = max([len(c["topic"]) for c in d["channels"]] + [7])
    lines.append(f"{'channel':{width}s} {'messages':>9s} {'first [s]':>10s} {'last [s]':>10s}  schema (encoding)")
    for c in d["channels"]:
        first = "–" if c["start_s"] is None else f"{c['start_s']:.3f}"
        last = "–" if c["end_s"] is None else f"{c['end_s']:.3f}"
        lines.append(f"{c['topic']:{width}s} {c['messages']:9d} {first:>10s} {last:>10s}  {c['schema']} "
                     f"({c['encoding']})")
    return "\n".join(lines)


def check_output(output: Path, inputs: list[Path], force: bool) -> None:
    """Refuse to write over an input file, or over an existing file unless ``force``."""
    out = Path(output)
    for p in inputs:
        if (out.exists() and p.exists() and os.path.samefile(out, p)) or out.resolve() == p.resolve():
            raise LogError(f"{out}: the output would overwrite the input {p}; choose another -o")
    if out.is_dir():
        raise LogError(f"{out}: is a directory; -o must name a file")
    if out.exists() and not force:
        raise LogError(f"{out}: exists; pass --force to replace it")
    if not out.parent.is_dir():
        raise LogError(f"{out}: the folder {out.parent} does not exist")


@dataclass
class Recovery:
    """What :func:`recover` wrote: ``messages`` on ``channels`` spanning ``start_s`` … ``end_s`` (simulated seconds;
    None without messages), whether the source was complete, where its scan stopped and why, and its size [bytes]."""

    messages: int
    channels: int
    start_s: float | None
    end_s: float | None
    source_complete: bool
    stopped: str | None
    scanned_bytes: int
    source_bytes: int


def recover(source: str | Path, output: str | Path, force: bool = False) -> Recovery:
    """Rewrite every readable record of ``source`` (complete chunks, metadata, attachments) as a valid file."""
    src = Path(source)
    if not src.exists():
        raise LogError(f"{src}: no such file")
    if src.is_dir():
        raise LogError(f"{src}: is a directory; name the .mcap or .part file to recover")
    out = Path(output)
    tmp = out.with_name(f".{out.name}.recovering")
    check_output(out, [src], force)
    check_output(tmp, [src], True)
    f = LogFile(src)
    library = f.library or "unknown"
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    n = 0
    first = last = None
    w = McapFile(out, library=library, part_path=tmp)
    try:
        for rec in f.records():
            if isinstance(rec, Schema):
                if rec.id not in schema_ids:
                    schema_ids[rec.id] = w.schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                if rec.id not in channel_ids:
                    channel_ids[rec.id] = w.channel(rec.topic, rec.message_encoding,
                                                    schema_ids.get(rec.schema_id, 0), rec.metadata)
            elif isinstance(rec, Message):
                cid = channel_ids.get(rec.channel_id)
                if cid is None:
                    continue
                w.write(cid, rec.log_time, rec.data, rec.sequence, publish_time_ns=rec.publish_time)
                n += 1
                first = rec.log_time if first is None else min(first, rec.log_time)
                last = rec.log_time if last is None else max(last, rec.log_time)
            elif isinstance(rec, Metadata):
                if rec.name != "recovery":
                    w.metadata(rec.name, rec.metadata)
            elif isinstance(rec, Attachment):
                w.attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        w.metadata("recovery", json_values({
            "source": src.name, "source_complete": f.complete, "messages": n,
            "stopped": f.scan_error or "", "scanned_bytes": f.scanned_bytes, "source_bytes": f.size}))
        w.close()
    except BaseException:
        w.discard()
        raise
    return Recovery(n, len(channel_ids), None if first is None else first / NS, None if last is None else last / NS,
                    f.complete, f.scan_error, f.scanned_bytes, f.size)
