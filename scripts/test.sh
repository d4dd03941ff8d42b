#!/usr/bin/env bash
# Set up (scripts/setup.sh), lint with ruff, build the documentation site strictly (a broken link or an
# unknown API reference fails; the site goes to a temporary folder), run the unit and end-to-end tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/ruff check .
# (not --quiet: mkdocs 1.6 then stops counting warnings, and --strict lets a broken link through)
site=$(mktemp -d)
NO_MKDOCS_2_WARNING=1 .venv/bin/mkdocs build --strict --site-dir "$site" >"$site.log" 2>&1 || { cat "$site.log"; exit 1; }
rm -rf "$site" "$site.log"
OMP_NUM_THREADS=1 .venv/bin/python -m pytest -q "$@"
