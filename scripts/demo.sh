#!/usr/bin/env bash
# Set up a virtual environment in .venv (if needed) and run the main job: the paper-scale co-simulation on the
# bundled urban scenario (high density, ~300 vehicles, 4 RSUs, VoI policy, 120 s warm-up + 60 s measured).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
.venv/bin/python -m pip install --quiet -e .
export OPENBLAS_NUM_THREADS=1
.venv/bin/isac-cosim run sumo_scenarios/urban_4lane/urban_4lane.sumocfg \
    --config sumo_scenarios/urban_4lane/paper.yaml "$@"
