"""One crash-safe MCAP file: written as ``NAME.part``, renamed to ``NAME`` once it is finished.

The file is written by mcap's own ``Writer`` with public options only: zstd chunks of 1 MiB (mcap's default
zstd level; mcap 1.6 offers no level option), every index, chunk CRCs. That ``Writer`` has no context manager
and cannot append, and a torn file keeps only its complete chunks (research note mcap-logging-study §3).
:class:`McapFile` adds:

* :meth:`~McapFile.close`: summary and footer, fsync, then the ``.part`` → final rename, so a complete file can
  be told from a crashed one by its name; idempotent;
* :meth:`~McapFile.abort`: stop *without* finishing: what was written is handed to the OS and the ``.part``
  stays, readable by scanning and by ``isac-cosim log recover``; :meth:`~McapFile.discard` deletes it instead
  (a failed conversion);
* as a context manager: :meth:`~McapFile.close` on a normal exit and on a clean shutdown (``KeyboardInterrupt``,
  ``SystemExit``), :meth:`~McapFile.abort` when an exception escapes the block;
* :meth:`~McapFile.flush`: close the open chunk and hand it to the OS (a SIGKILL then loses only what came after);
* registration of the log's channels (:mod:`schemas`: protobuf with the embedded descriptor set, or JSON with a
  JSON Schema).

File naming of a run directory (:func:`segment_name`): ``run.mcap`` for an unsegmented run, else ``run-0001.mcap``,
``run-0002.mcap``, … (``recording.segment_s``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType

from mcap.writer import CompressionType, IndexType, Writer

from isac_cosim import __version__
from isac_cosim.recording.schemas import JSON_CHANNELS, PROTOBUF_CHANNELS, channel_metadata

LIBRARY = f"isac-cosim/{__version__}"
"""MCAP header ``library`` of every file the project writes (readers check the ``isac-cosim/`` prefix)."""
CHUNK_BYTES = 1 << 20
PART_SUFFIX = ".part"
RUN_STEM = "run"


def segment_name(index: int | None) -> str:
    """``run.mcap`` (index None) or ``run-0001.mcap`` for segment 1, …"""
    return f"{RUN_STEM}.mcap" if index is None else f"{RUN_STEM}-{index:04d}.mcap"


def segment_number(name: str) -> int | None:
    """The segment number of ``run-0001.mcap`` (or its ``.part``), else None."""
    base = name.removesuffix(PART_SUFFIX)
    stem = f"{RUN_STEM}-"
    if base.startswith(stem) and base.endswith(".mcap") and base[len(stem):-5].isdigit():
        return int(base[len(stem):-5])
    return None


class McapFile:
    """One MCAP file being written; see the module docstring. Not thread-safe (one writer per process)."""

    def __init__(self, path: Path, *, library: str = LIBRARY, chunk_bytes: int = CHUNK_BYTES,
                 compression: CompressionType = CompressionType.ZSTD, part_path: Path | None = None,
                 chunked: bool = True) -> None:
        """``chunked=False``: no chunks (and no compression), every message reaches the file as it is written (a
        small log read while it grows, such as the training curves')."""
        self.path = Path(path)
        self.part_path = Path(part_path) if part_path is not None else self.path.with_name(self.path.name + PART_SUFFIX)
        self._stream = open(self.part_path, "wb")
        self.writer = Writer(self._stream, chunk_size=chunk_bytes, compression=compression,
                             index_types=IndexType.ALL, use_chunking=chunked)
        self.writer.start(profile="", library=library)
        self.channels: dict[str, int] = {}
        self._schemas: dict[tuple[str, str], int] = {}
        self.closed = False
        self.finished = False

    # ------------------------------------------------------------------------------------------ registration
    def schema(self, name: str, encoding: str, data: bytes) -> int:
        """The id of schema ``name`` in ``encoding`` (``protobuf``: a FileDescriptorSet; ``jsonschema``: JSON
        Schema text), registered on first use."""
        key = (name, encoding)
        if key not in self._schemas:
            self._schemas[key] = self.writer.register_schema(name=name, encoding=encoding, data=data)
        return self._schemas[key]

    def log_channel(self, topic: str) -> int:
        """Register one of the log's channels (:mod:`schemas`) and return its id."""
        if topic in PROTOBUF_CHANNELS:
            spec = PROTOBUF_CHANNELS[topic]
            sid = self.schema(spec.full_name, "protobuf", spec.file_descriptor_set())
            encoding = "protobuf"
        else:
            name, js, _ = JSON_CHANNELS[topic]
            sid = self.schema(name, "jsonschema", json.dumps(js).encode())
            encoding = "json"
        return self.channel(topic, encoding, sid, channel_metadata(topic))

    def channel(self, topic: str, message_encoding: str, schema_id: int,
                metadata: Mapping[str, str] | None = None) -> int:
        """Register ``topic`` with its message encoding, schema and metadata; returns the channel id (also kept in
        :attr:`channels`)."""
        cid = self.writer.register_channel(topic=topic, message_encoding=message_encoding, schema_id=schema_id,
                                           metadata=dict(metadata or {}))
        self.channels[topic] = cid
        return cid

    # ------------------------------------------------------------------------------------------ data
    def write(self, channel_id: int, time_ns: int, data: bytes, sequence: int = 0,
              publish_time_ns: int | None = None) -> None:
        """Add one message to channel ``channel_id`` at log time ``time_ns`` [ns] (its publish time too, unless
        given)."""
        self.writer.add_message(channel_id=channel_id, log_time=time_ns, data=data,
                                publish_time=time_ns if publish_time_ns is None else publish_time_ns,
                                sequence=sequence)

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a named metadata record of string pairs (the manifest, the run's summary)."""
        self.writer.add_metadata(name, dict(data))

    def attachment(self, create_time_ns: int, log_time_ns: int, name: str, media_type: str, data: bytes) -> None:
        """Add an attachment (a file's bytes with its name and media type; times in ns)."""
        self.writer.add_attachment(create_time_ns, log_time_ns, name, media_type, data)

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS (no fsync)."""
        self.writer.flush()

    # ------------------------------------------------------------------------------------------ ending
    def close(self, rename: bool = True) -> Path:
        """Write the summary and footer, fsync, close and rename ``.part`` → final. Idempotent."""
        if self.closed:
            return self.path if self.finished and rename else self.part_path
        self.closed = True
        try:
            self.writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
        finally:
            self._stream.close()
        self.finished = True
        if rename:
            os.replace(self.part_path, self.path)
            return self.path
        return self.part_path

    def abort(self) -> Path:
        """Stop without finishing: hand what was written (complete records) to the OS and keep the ``.part``.

        No summary or footer is written, so readers see an incomplete file (read by scanning; ``log recover``
        rewrites it). Errors while flushing (the writer may be what failed) are ignored. Idempotent.
        """
        if not self.closed:
            self.closed = True
            try:
                self.writer.flush()
                self._stream.flush()
                os.fsync(self._stream.fileno())
            except Exception:
                pass
            finally:
                self._stream.close()
        return self.part_path

    def discard(self) -> None:
        """Stop without finishing and delete the ``.part`` file (a failed conversion)."""
        if not self.closed:
            self.closed = True
            self._stream.close()
        self.part_path.unlink(missing_ok=True)

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is None or not isinstance(exc, Exception):
            self.close()
        else:
            self.abort()


__all__ = ["CHUNK_BYTES", "LIBRARY", "PART_SUFFIX", "RUN_STEM", "McapFile", "segment_name", "segment_number"]
