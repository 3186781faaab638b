"""Truncated files: the scanning reader and ``log recover`` keep every complete chunk, and nothing after it."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from isac_cosim.recording import LogError, RunLog
from isac_cosim.recording.tools import recover


def _chunks(path) -> list[tuple[int, int]]:
    """(end offset, messages) of every chunk of an intact file, from its chunk index."""
    out = []
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 1 + 8)
            from mcap.data_stream import ReadDataStream

            chunk = Chunk.read(ReadDataStream(f))
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            out.append((ci.chunk_start_offset + ci.chunk_length, n))
    return out


def _messages(path) -> list[bytes]:
    with open(path, "rb") as f:
        return [r.data for r in StreamReader(f).records if isinstance(r, Message)]


def _cut_offsets(size: int, chunks: list[tuple[int, int]], rng: np.random.Generator) -> list[int]:
    ends = [e for e, _ in chunks]
    special = [ends[0], ends[0] + 5, ends[len(ends) // 2], ends[-1] + 3, size - 1]
    return sorted(set(special + rng.integers(ends[0] + 1, size, 12).tolist()))


def test_random_cuts_recover_up_to_the_last_complete_chunk(fake_log, tmp_path) -> None:
    _, intact = fake_log
    data = intact.read_bytes()
    chunks = _chunks(intact)
    assert len(chunks) >= 5, "the fixture must span several chunks (one per simulated second)"
    everything = _messages(intact)
    rng = np.random.default_rng(5)
    for cut in _cut_offsets(len(data), chunks, rng):
        expected = sum(n for end, n in chunks if end <= cut)
        part = tmp_path / f"cut{cut}.mcap.part"
        part.write_bytes(data[:cut])
        digest = hashlib.sha256(part.read_bytes()).hexdigest()
        log = RunLog(part)
        assert log.recovered_by_scan and not log.complete, cut
        got = sum(c.message_count for c in log.channels.values())
        assert got == expected, (cut, got, expected)
        assert log.warnings and "scanning" in log.warnings[0]
        assert log.columns("/safety/metrics")["log_time_s"].size == log.channels["/safety/metrics"].message_count
        out = tmp_path / f"cut{cut}.mcap"
        r = recover(part, out)
        assert r.messages == expected
        with open(out, "rb") as f:
            reader = make_reader(f)
            s = reader.get_summary()
            assert s is not None and s.statistics.message_count == expected
            assert sum(1 for _ in reader.iter_messages()) == expected
            assert {m.name for m in reader.iter_metadata()} >= {"config", "manifest", "recording", "recovery"}
        assert _messages(out) == everything[:expected], "recovered messages are the file's first ones, unchanged"
        assert RunLog(out).complete
        assert hashlib.sha256(part.read_bytes()).hexdigest() == digest, "the input is never modified"


def test_a_cut_inside_the_first_chunk_keeps_nothing_but_recovers_a_valid_file(fake_log, tmp_path) -> None:
    _, intact = fake_log
    first_end = _chunks(intact)[0][0]
    part = tmp_path / "early.mcap.part"
    part.write_bytes(intact.read_bytes()[:first_end - 10])
    with pytest.raises(LogError, match="cut before its channels"):
        RunLog(part)
    r = recover(part, tmp_path / "early.mcap")
    assert r.messages == 0
    with open(tmp_path / "early.mcap", "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == 0


def test_a_complete_file_recovers_to_an_equivalent_file(fake_log, tmp_path) -> None:
    _, intact = fake_log
    r = recover(intact, tmp_path / "copy.mcap")
    assert r.source_complete and r.messages == len(_messages(intact))
    assert _messages(tmp_path / "copy.mcap") == _messages(intact)
    assert RunLog(tmp_path / "copy.mcap").metadata["metrics"] == RunLog(intact).metadata["metrics"]


def test_a_corrupt_chunk_ends_the_scan_there_and_keeps_the_chunks_before_it(fake_log, tmp_path) -> None:
    _, intact = fake_log
    chunks = _chunks(intact)
    data = bytearray(intact.read_bytes()[: chunks[-1][0]])
    third_start = chunks[1][0]
    flipped = third_start + (chunks[2][0] - third_start) // 2
    data[flipped] ^= 0xFF  # a byte in the middle of the third chunk
    part = tmp_path / "corrupt.mcap.part"
    part.write_bytes(bytes(data))
    log = RunLog(part)
    kept = chunks[0][1] + chunks[1][1]
    assert log.recovered_by_scan and sum(c.message_count for c in log.channels.values()) == kept
    assert "CRCValidationError" in log.warnings[0], log.warnings
    assert third_start <= log.files[0].scanned_bytes < flipped, "the scan kept the second chunk's message indexes"
    assert sum(log.columns(t)["log_time_s"].size for t in log.channels) == kept
    assert recover(part, tmp_path / "corrupt.mcap").messages == kept
