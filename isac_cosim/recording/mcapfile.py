"""A crash-safe MCAP file: written as ``NAME.part``, renamed to ``NAME`` once ``finish()`` has run.

mcap 1.6's ``Writer`` (zstd, 1 MiB chunks, every index) has no context manager and cannot append, and a
torn file keeps only its complete chunks (research note §3). :class:`McapFile` adds:

* the ``.part`` → final rename, after an fsync, so a complete file can be told from a crashed one by its name;
* zstd level 1 chunks instead of 3 (:data:`ZSTD_LEVEL`);
* ``flush()``, which closes the open chunk and hands it to the OS: a SIGKILL loses only what came after;
* registration of the log's channels (protobuf with the embedded descriptor set, or JSON with a JSON Schema);
* a context manager and an idempotent :meth:`close`.

File naming of a run directory (:func:`segment_name`): ``run.mcap`` for an unsegmented run, else ``run-0001.mcap``,
``run-0002.mcap``, … (``recording.segment_s``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Mapping

import zlib

import zstandard
from mcap.records import Chunk, ChunkIndex
from mcap.writer import CompressionType, IndexType, Writer

from isac_cosim import __version__
from isac_cosim.recording.schemas import JSON_CHANNELS, PROTOBUF_CHANNELS, channel_metadata

LIBRARY = f"isac-cosim/{__version__}"
"""MCAP header ``library`` of every file the project writes (readers check the ``isac-cosim/`` prefix)."""
CHUNK_BYTES = 1 << 20
PART_SUFFIX = ".part"
RUN_STEM = "run"


ZSTD_LEVEL = 1
"""zstd level of the chunks. mcap's Writer uses level 3; level 1 writes ~6 % larger files but, measured at paper
scale, cut the recording overhead of the co-simulation from ~12.5 % to ~9 % of its wall time (mostly fewer cache
misses for the co-simulation)."""


class _Writer(Writer):
    """mcap's ``Writer`` compressing chunks with zstd level :data:`ZSTD_LEVEL` (the file format is unchanged).

    Overrides the private ``Writer.__finalize_chunk`` with the same steps as mcap 1.6 but a reusable
    ``ZstdCompressor``. If a future mcap changes those internals, it falls back to mcap's own method.
    """

    _compressor = zstandard.ZstdCompressor(level=ZSTD_LEVEL)

    def _Writer__finalize_chunk(self) -> None:  # noqa: N802  (the name-mangled private method of Writer)
        try:
            builder = self._Writer__chunk_builder
            if not builder or builder.num_messages == 0 or self._Writer__compression != CompressionType.ZSTD:
                return super()._Writer__finalize_chunk()
            stats = self._Writer__statistics
            record_builder = self._Writer__record_builder
            stream = self._Writer__stream
            index_types = self._Writer__index_types
            enable_crcs = self._Writer__enable_crcs
            chunk_indices = self._Writer__chunk_indices
        except AttributeError:
            return super()._Writer__finalize_chunk()
        stats.chunk_count += 1
        chunk_data = builder.end()
        compressed = self._compressor.compress(chunk_data)
        chunk = Chunk(compression="zstd", data=compressed, message_start_time=builder.message_start_time,
                      message_end_time=builder.message_end_time,
                      uncompressed_crc=zlib.crc32(chunk_data) if enable_crcs else 0,
                      uncompressed_size=len(chunk_data))
        self._Writer__flush()
        chunk_start_offset = stream.tell()
        chunk.write(record_builder)
        chunk_index = ChunkIndex(message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
                                 chunk_start_offset=chunk_start_offset, chunk_length=record_builder.count,
                                 message_index_offsets={}, message_index_length=0, compression=chunk.compression,
                                 compressed_size=len(compressed), uncompressed_size=chunk.uncompressed_size)
        self._Writer__flush()
        message_index_start_offset = stream.tell()
        if index_types & IndexType.MESSAGE:
            for channel_id, index in builder.message_indices.items():
                chunk_index.message_index_offsets[channel_id] = message_index_start_offset + record_builder.count
                index.write(record_builder)
        chunk_index.message_index_length = record_builder.count
        self._Writer__flush()
        chunk_indices.append(chunk_index)
        builder.reset()


def segment_name(index: int | None) -> str:
    """``run.mcap`` (index None) or ``run-0001.mcap`` for segment 1, …"""
    return f"{RUN_STEM}.mcap" if index is None else f"{RUN_STEM}-{index:04d}.mcap"


class McapFile:
    """One MCAP file being written; see the module docstring. Not thread-safe (one writer per process)."""

    def __init__(self, path: Path, *, library: str = LIBRARY, chunk_bytes: int = CHUNK_BYTES,
                 compression: CompressionType = CompressionType.ZSTD, part_path: Path | None = None) -> None:
        self.path = Path(path)
        self.part_path = Path(part_path) if part_path is not None else self.path.with_name(self.path.name + PART_SUFFIX)
        self._stream = open(self.part_path, "wb")
        self.writer = _Writer(self._stream, chunk_size=chunk_bytes, compression=compression,
                              index_types=IndexType.ALL)
        self.writer.start(profile="", library=library)
        self.channels: dict[str, int] = {}
        self._schemas: dict[tuple[str, str], int] = {}
        self.closed = False

    # ------------------------------------------------------------------------------------------ registration
    def schema(self, name: str, encoding: str, data: bytes) -> int:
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
        cid = self.writer.register_channel(topic=topic, message_encoding=message_encoding, schema_id=schema_id,
                                           metadata=dict(metadata or {}))
        self.channels[topic] = cid
        return cid

    # ------------------------------------------------------------------------------------------ data
    def write(self, channel_id: int, time_ns: int, data: bytes, sequence: int = 0) -> None:
        self.writer.add_message(channel_id=channel_id, log_time=time_ns, data=data, publish_time=time_ns,
                                sequence=sequence)

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        self.writer.add_metadata(name, dict(data))

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS (no fsync)."""
        self.writer.flush()

    def close(self, rename: bool = True) -> Path:
        """Write the summary and footer, fsync, close and rename ``.part`` → final. Idempotent."""
        if self.closed:
            return self.path if rename else self.part_path
        self.closed = True
        try:
            self.writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
        finally:
            self._stream.close()
        if rename:
            os.replace(self.part_path, self.path)
            return self.path
        return self.part_path

    def abort(self) -> None:
        """Stop without finishing: close the stream and delete the ``.part`` file (a failed conversion)."""
        if not self.closed:
            self.closed = True
            self._stream.close()
        self.part_path.unlink(missing_ok=True)

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def json_text(value: object) -> str:
    """Strict JSON (non-finite floats become null, as in metrics.json); anything else unknown becomes a string."""
    try:
        return json.dumps(value, allow_nan=False, default=str)
    except ValueError:
        return json.dumps(_finite(value), allow_nan=False, default=str)


def _finite(value: object) -> object:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def json_values(data: Mapping[str, object]) -> dict[str, str]:
    """One metadata entry per top-level key, the value as JSON (manifest, metrics)."""
    return {str(k): json_text(v) for k, v in data.items()}


def flatten(prefix: str, value: object, out: dict[str, str]) -> dict[str, str]:
    """Flatten nested mappings to dotted keys with JSON values (the config; its keys hold no dots)."""
    if isinstance(value, Mapping) and value:
        for k, v in value.items():
            flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    else:
        out[prefix] = json_text(value)
    return out


def unflatten(data: Mapping[str, str]) -> dict:
    """Inverse of :func:`flatten` (values parsed as JSON)."""
    out: dict = {}
    for key, text in data.items():
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                nxt = node[p] = {}
            node = nxt
        try:
            node[parts[-1]] = json.loads(text)
        except ValueError:
            node[parts[-1]] = text
    return out
