"""Shared fixtures. Tests that start libsumo are marked ``sumo`` (they run in the default suite; each starts at
most one simulation per process at a time, as libsumo requires)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "sumo_scenarios" / "tiny" / "tiny.sumocfg"
URBAN = REPO / "sumo_scenarios" / "urban_4lane" / "urban_4lane.sumocfg"


@pytest.fixture
def tiny_cfg() -> Path:
    return TINY


@pytest.fixture
def urban_cfg() -> Path:
    return URBAN
