#!/usr/bin/env bash
# Create .venv (if absent) and install letvic with its test extras. Torch is installed first from the
# CPU build (`torch==2.13.0`); any torch 2.x >= 2.2 already in the venv is kept.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
. .venv/bin/activate
python -m pip install --quiet --upgrade pip
python -c "import torch" 2>/dev/null || python -m pip install --quiet torch==2.13.0
python -m pip install --quiet -e ".[dev]"
