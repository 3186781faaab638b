"""MCAP logging of a run (issue 5), on the ``mcap`` library's own writer, readers and decoder factories.

* :func:`open_recorder` / :class:`Recorder` (``recorder.py``): an observer of ``CoSimulation`` writing
  ``RUN_DIR/run.mcap`` (or ``run-0001.mcap``, … with ``recording.segment_s``), crash-safe; it composes the
  segmented writer (``segments.py``, files of ``mcapfile.py``) and one encoder per channel (``encoders.py``);
* :class:`RunLog` (``reader.py``): NumPy columns per channel and time window, also from truncated files;
* ``replay.py``: the run summary recomputed from the log alone; ``tools.py``: ``log info`` and ``log recover``;
* ``foxglove.py``: a Foxglove/Lichtblick view (scene messages) built offline from a log;
* ``schemas.py``: the channels and their protobuf / JSON schemas; ``wire.py``: protobuf wire encoding from NumPy;
  ``jsontext.py``: strict JSON for JSON channels and metadata; ``cli.py``: the ``replay`` and ``log`` commands.
"""

from __future__ import annotations

from isac_cosim.recording.recorder import Recorder, open_recorder


def __getattr__(name: str):
    if name in ("RunLog", "LogError"):
        from isac_cosim.recording import reader

        return getattr(reader, name)
    raise AttributeError(name)


__all__ = ["LogError", "Recorder", "RunLog", "open_recorder"]
