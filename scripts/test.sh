#!/usr/bin/env bash
# Set up a virtual environment in .venv (if needed) and run the test suite (the README's test command).
# Slow tests (long SUMO runs, full benchmarks) are excluded; run them with: .venv/bin/python -m pytest -m slow
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
.venv/bin/python -m pip install --quiet -e '.[dev]'
export OPENBLAS_NUM_THREADS=1
.venv/bin/ruff check .
.venv/bin/python -m mypy
.venv/bin/python -m pytest -m "not slow" -q
