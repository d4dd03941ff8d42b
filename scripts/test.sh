#!/usr/bin/env bash
# Set up (scripts/setup.sh), lint with ruff, run the unit and end-to-end tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check .
OMP_NUM_THREADS=1 .venv/bin/python -m pytest -q "$@"
