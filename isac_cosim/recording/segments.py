"""The files of one run's log: a segmented, crash-safe writer (it knows files and time, not what is in them).

:class:`SegmentedWriter` writes ``OUT_DIR/run.mcap`` or, with ``segment_s``, ``run-0001.mcap``,
``run-0002.mcap``, … each a complete file of its own (:class:`~isac_cosim.recording.mcapfile.McapFile`: written as
``.part``, fsynced and renamed when finished). Every file gets the same channels and, at its start, the
metadata records of ``file_metadata(segment)``; the caller writes what makes a file self-describing (the
config message, the registries so far) when :meth:`SegmentedWriter.advance` says a new file has begun.

Time is simulated time in ns, given by the caller at the start of every long-term slot
(:meth:`~SegmentedWriter.advance`): a new segment starts once ``segment_s`` have passed since the current one
began, and the open chunk is flushed to the OS every ``flush_every_s``, so a SIGKILL loses at most that much.
Sequence numbers count per channel over the whole run.

A previous run's log files in ``OUT_DIR`` (``run.mcap``, ``run-NNNN.mcap`` and their ``.part``) are deleted when
the writer starts, since they would mix with this run's segments.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from isac_cosim.recording.mcapfile import PART_SUFFIX, RUN_STEM, McapFile, segment_name, segment_number

NS = 1_000_000_000
TIME_SLACK_NS = 1000
"""Rounding slack when comparing simulated times (1 µs)."""

FileMetadata = Callable[[int], Mapping[str, Mapping[str, str]]]
"""``segment number → {metadata record name: {key: value}}`` written at the start of each file."""


def seconds_to_ns(time_s: float) -> int:
    """Simulated seconds as integer log time [ns], rounded to the nearest nanosecond."""
    return int(round(time_s * NS))


def remove_stale_logs(out_dir: Path) -> None:
    """Delete an earlier run's log files from ``out_dir`` (``run.mcap``, ``run-NNNN.mcap``, their ``.part``)."""
    for p in out_dir.glob(f"{RUN_STEM}*.mcap*"):
        name = p.name.removesuffix(PART_SUFFIX)
        if p.is_file() and (name == segment_name(None) or segment_number(p.name) is not None):
            p.unlink()


class SegmentedWriter:
    """Writes one run's log files; see the module docstring.

    ``topics``: the channels of every file (see :meth:`McapFile.log_channel`). ``flush_every_s`` and
    ``segment_s`` (None: one file) are simulated seconds.
    """

    def __init__(self, out_dir: Path, topics: Sequence[str], *, flush_every_s: float, segment_s: float | None,
                 file_metadata: FileMetadata) -> None:
        self.out_dir = Path(out_dir)
        self.topics = tuple(topics)
        self.segmented = segment_s is not None
        self._flush_ns = seconds_to_ns(flush_every_s)
        self._segment_ns = None if segment_s is None else seconds_to_ns(segment_s)
        self._file_metadata = file_metadata
        self._seq = dict.fromkeys(self.topics, 0)
        self._files: list[McapFile] = []
        self._file: McapFile | None = None
        self._ids: dict[str, int] = {}
        self._fresh = True
        self._segment_start_ns: int | None = None
        self._last_flush_ns: int | None = None
        self.segment = 0
        self.closed = False
        self.out_dir.mkdir(parents=True, exist_ok=True)
        remove_stale_logs(self.out_dir)
        self._open()

    @property
    def paths(self) -> list[Path]:
        """The run's files: final names of finished files and of the one being written, ``.part`` if aborted."""
        return [f.part_path if f.closed and not f.finished else f.path for f in self._files]

    def _open(self) -> None:
        self.segment += 1
        f = McapFile(self.out_dir / segment_name(self.segment if self.segmented else None))
        self._files.append(f)
        for name, data in self._file_metadata(self.segment).items():
            f.metadata(name, data)
        self._ids = {t: f.log_channel(t) for t in self.topics}
        self._file = f
        self._fresh = True

    def advance(self, t_ns: int) -> bool:
        """The simulated clock reached ``t_ns`` (start of a long-term slot): start a new segment or flush when due.

        Returns True when the current file holds no message yet: the caller writes its preamble now.
        """
        if self._segment_start_ns is None:
            self._segment_start_ns = t_ns
        elif self._segment_ns is not None and t_ns - self._segment_start_ns >= self._segment_ns - TIME_SLACK_NS:
            self._current().close()
            self._open()
            self._segment_start_ns = t_ns
            self._last_flush_ns = None
        if self._last_flush_ns is None or t_ns - self._last_flush_ns >= self._flush_ns - TIME_SLACK_NS:
            self._current().flush()
            self._last_flush_ns = t_ns
        fresh, self._fresh = self._fresh, False
        return fresh

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Write one message on ``topic`` at log time ``t_ns`` [ns] into the current file (per-topic sequence
        numbers count on across files)."""
        seq = self._seq[topic]
        self._seq[topic] = seq + 1
        self._current().write(self._ids[topic], t_ns, data, seq)

    def flush(self) -> None:
        """Close the current file's open chunk and hand it to the OS (nothing once closed)."""
        if not self.closed:
            self._current().flush()

    def close(self, metadata: Mapping[str, Mapping[str, str]] | None = None) -> list[Path]:
        """Finish the current file (with the extra ``metadata`` records) and rename it. Idempotent."""
        if not self.closed:
            self.closed = True
            f = self._current()
            try:
                for name, data in (metadata or {}).items():
                    f.metadata(name, data)
            except Exception:
                f.abort()
                raise
            f.close()
        return self.paths

    def abort(self) -> list[Path]:
        """Stop without finishing the current file: it stays ``.part`` (see :meth:`McapFile.abort`). Idempotent."""
        if not self.closed:
            self.closed = True
            self._current().abort()
        return self.paths

    def _current(self) -> McapFile:
        assert self._file is not None
        return self._file


__all__ = ["SegmentedWriter", "remove_stale_logs", "seconds_to_ns"]
