#!/usr/bin/env bash
# Session 17: a larger evaluation set for reading margins - 20 fresh sequences of the benchmark preset simulated with
# master seed 1 (every sequence's generator is seeded by (seed, index), so none of them is a training, val or test
# scene of the seed-0 data the models were trained and chosen on), all 20 put in the val split (2400 frames, 5x the
# suite's val), then Table I's latency suite at 0 ms on them with the shipped checkpoints (or MODELS=... / ASSETS=...).
#   bash checkpoints/ab/heldout17.sh [OUT]        (default bench_s17_heldout)
#   TABLE_ONLY=1 bash checkpoints/ab/heldout17.sh [OUT]   (the per-class table of a finished OUT only)
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
ROOT=${ROOT:-/work/data/sim_heldout_s1}
out=${1:-bench_s17_heldout}
if [ -z "${TABLE_ONLY:-}" ]; then
  [ -f "$ROOT/cooperative-split-data-spd.json" ] || letvic simulate "$ROOT" --preset benchmark --seed 1 --no-progress
  python - "$ROOT/cooperative-split-data-spd.json" <<'PY'
import json, sys
path = sys.argv[1]
split = json.load(open(path))
for key, parts in split.items():  # every sequence and frame of every part into val
    split[key] = {"train": [], "val": sorted(x for ids in parts.values() for x in ids), "test": []}
json.dump(split, open(path, "w"))
PY
  models=${MODELS:-letvic_small,letv_small,pointpillars_small_early,pointpillars_small_vehicle,pointpillars_small_late,pointpillars_small_intermediate}
  letvic benchmark --data "$ROOT" --split val --suite latency --latencies 0 --models "$models" --out "$out" --threads 1 \
    --visual-frames 0 --no-progress ${ASSETS:+--assets "$ASSETS"}
fi
python benchmarks/suite_per_class.py "$out"   # the per-class table (car AP@0.5 m and ATE added since session 22)
