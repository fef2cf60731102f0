#!/usr/bin/env bash
# Set up the venv and run the main job on built-in data. Extra arguments go to the command.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
letvic demo "$@"
