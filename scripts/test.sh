#!/usr/bin/env bash
# Set up the venv and run the fast test suite (slow tests: add `-m slow`). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
python -m pytest "$@"
