"""Shared pytest setup. Tests that start libsumo are marked ``sumo``; long ones ``slow`` (excluded from CI)."""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
