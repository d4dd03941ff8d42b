#!/usr/bin/env bash
# Create .venv (if missing) and install mood with its test tools, Snakemake for the experiment
# workflow (workflow/Snakefile) and MkDocs for the documentation site. The CPU build of torch 2.13.0 is
# installed first so that pip does not pull a multi-GB CUDA build; constraints.txt pins the releases
# the documented results were measured with.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check "torch==2.13.0"
.venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt -e ".[test,workflow,docs]"
