"""Fixtures of the recording tests (helpers live in ``recording_support.py``)."""

from __future__ import annotations

from pathlib import Path

import pytest
from recording_support import fake_run


@pytest.fixture(scope="session")
def fake_log(tmp_path_factory) -> tuple[dict, Path]:
    """One recorded fake-backend run (nearest policy, radio served): (summary, run.mcap)."""
    out = tmp_path_factory.mktemp("fake_run")
    summary, paths = fake_run(out, "nearest", duration_s=6.0)
    return summary, paths[0]
