"""Shared pytest setup. Tests that start libsumo are marked ``sumo``; long ones ``slow`` (excluded from CI)."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


import pytest


@pytest.fixture(autouse=True)
def _no_leaked_simulation():
    """libsumo holds one simulation per process: a test that leaves one running fails here, not in its neighbour."""
    yield
    from isac_cosim.traffic import sumo

    if sumo.simulation_active():
        for backend in list(sumo._ACTIVE):
            backend.close()
        pytest.fail("the test left a libsumo simulation running (close the backend or environment)")
