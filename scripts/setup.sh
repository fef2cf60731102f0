#!/usr/bin/env bash
# Create .venv (if absent) and install letvic with its test extras (dev, and viz3d for the recording
# tests). Torch is installed first from the CPU build (`torch==2.13.0`); any torch 2.x >= 2.2 already
# in the venv is kept. A venv this script already set up for this checkout and this pyproject.toml is
# reused without calling pip, so that the commands built on it also run offline and in a read-only
# checkout.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
. .venv/bin/activate
stamp=.venv/letvic-setup.stamp
# what the stamp records: the checkout's path and pyproject.toml's digest
wanted=$(python -c 'import hashlib, pathlib; print(pathlib.Path.cwd().resolve(), hashlib.sha256(pathlib.Path("pyproject.toml").read_bytes()).hexdigest())')
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$wanted" ] \
    && python -c 'import pathlib, letvic, pytest, pytest_timeout, hypothesis; assert pathlib.Path(letvic.__file__).resolve().is_relative_to(pathlib.Path("src").resolve())' 2>/dev/null; then
    exit 0
fi
python -m pip install --quiet --upgrade pip
python -c "import torch" 2>/dev/null || python -m pip install --quiet torch==2.13.0
python -m pip install --quiet -e ".[dev,viz3d]"
printf '%s\n' "$wanted" > "$stamp"
