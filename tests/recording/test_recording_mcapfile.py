"""The crash-safe MCAP file: the zstd-level override is really used, the file is valid, .part → final."""

from __future__ import annotations

from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from isac_cosim.recording import mcapfile


def test_chunks_are_compressed_by_the_level_override_and_read_back(tmp_path, monkeypatch) -> None:
    calls = []
    real = mcapfile._Writer._compressor

    class Spy:
        def compress(self, data: bytes) -> bytes:
            calls.append(len(data))
            return real.compress(data)

    monkeypatch.setattr(mcapfile._Writer, "_compressor", Spy())
    f = mcapfile.McapFile(tmp_path / "x.mcap", chunk_bytes=4096)
    sid = f.schema("s", "jsonschema", b"{}")
    cid = f.channel("/a", "json", sid)
    for i in range(200):
        f.write(cid, i * 1000, b'{"i": %d, "pad": "%s"}' % (i, b"x" * 50), i)
        if i == 100:
            f.flush()
    assert f.part_path.exists() and not f.path.exists()
    f.close()
    f.close()
    assert f.path.exists() and not f.part_path.exists()
    assert len(calls) >= 3, "every chunk went through the override"
    with open(f.path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 200 and len(summary.chunk_indexes) == len(calls)
        assert [m.sequence for _, _, m in reader.iter_messages()] == list(range(200))
    with open(f.path, "rb") as fh:
        chunks = [r for r in StreamReader(fh, emit_chunks=True, validate_crcs=True).records if isinstance(r, Chunk)]
    assert chunks and all(c.compression == "zstd" and c.uncompressed_crc != 0 for c in chunks)
