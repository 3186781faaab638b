"""Paths of the bundled scenarios, for tests (a plainly named module: every test folder's conftest is 'conftest')."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "sumo_scenarios" / "tiny" / "tiny.sumocfg"
URBAN = REPO / "sumo_scenarios" / "urban_4lane" / "urban_4lane.sumocfg"
