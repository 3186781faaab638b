"""The crash-safe MCAP file: mcap's own Writer (public options only), .part → final on close, the .part kept on
an exception (readable by scanning), deleted by discard."""

from __future__ import annotations

import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from isac_cosim.recording import mcapfile


def _write_some(f: mcapfile.McapFile, n: int = 200, flush_at: int | None = 100) -> None:
    sid = f.schema("s", "jsonschema", b"{}")
    cid = f.channel("/a", "json", sid)
    for i in range(n):
        f.write(cid, i * 1000, b'{"i": %d, "pad": "%s"}' % (i, b"x" * 50), i)
        if i == flush_at:
            f.flush()


def test_a_closed_file_is_valid_compressed_and_renamed(tmp_path) -> None:
    f = mcapfile.McapFile(tmp_path / "x.mcap", chunk_bytes=4096)
    assert type(f.writer) is Writer, "mcap's Writer itself, no subclass overriding its internals"
    _write_some(f)
    assert f.part_path.exists() and not f.path.exists()
    assert f.close() == f.path
    assert f.close() == f.path, "idempotent"
    assert f.path.exists() and not f.part_path.exists()
    with open(f.path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 200 and len(summary.chunk_indexes) >= 3
        assert [m.sequence for _, _, m in reader.iter_messages()] == list(range(200))
    with open(f.path, "rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True, validate_crcs=True).records if isinstance(r, Chunk)]
    assert len(chunks) == len(summary.chunk_indexes)
    assert all(c.compression == "zstd" and c.uncompressed_crc != 0 for c in chunks)
    assert sum(len(c.data) for c in chunks) < sum(c.uncompressed_size for c in chunks) / 2, "compressed"


def test_an_exception_in_the_block_leaves_the_part_file_with_everything_written(tmp_path) -> None:
    with pytest.raises(RuntimeError, match="boom"):
        with mcapfile.McapFile(tmp_path / "x.mcap", chunk_bytes=1 << 20) as f:
            _write_some(f, n=50, flush_at=None)
            raise RuntimeError("boom")
    assert f.closed and not f.finished
    assert f.part_path.exists() and not f.path.exists(), "not finished as if complete"
    got = []
    with open(f.part_path, "rb") as fh:
        with pytest.raises(EndOfFile):  # no summary, no footer: the file simply ends after the last chunk
            for _, _, m in NonSeekingReader(fh).iter_messages(log_time_order=False):
                got.append(m.sequence)
    assert got == list(range(50)), "abort hands the open chunk to the OS"


def test_a_clean_shutdown_in_the_block_finishes_the_file(tmp_path) -> None:
    with pytest.raises(KeyboardInterrupt):
        with mcapfile.McapFile(tmp_path / "x.mcap") as f:
            _write_some(f, n=10)
            raise KeyboardInterrupt
    assert f.finished and f.path.exists() and not f.part_path.exists()


def test_discard_deletes_the_part_file(tmp_path) -> None:
    f = mcapfile.McapFile(tmp_path / "x.mcap", part_path=tmp_path / ".x.tmp")
    _write_some(f, n=5)
    f.discard()
    assert not (tmp_path / ".x.tmp").exists() and not f.path.exists()


def test_segment_names_round_trip() -> None:
    assert mcapfile.segment_name(None) == "run.mcap" and mcapfile.segment_name(12) == "run-0012.mcap"
    assert mcapfile.segment_number("run-0012.mcap") == 12 == mcapfile.segment_number("run-0012.mcap.part")
    assert mcapfile.segment_number("run.mcap") is None and mcapfile.segment_number("run-x.mcap") is None
