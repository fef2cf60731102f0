#!/usr/bin/env bash
# Session 21: the evaluation of chain18full.sh's pair (letvic_scale, letv) once both tracking stages have finished.
# Both trained with their shipped counterpart's whole inference lifecycle (letvic_small's / letv_small's
# TrackingConfig, chosen on train in sessions 14-16: the `small` preset's plus chain18full.sh's keys); the script
# checks that first. Then both final checkpoints are evaluated, two processes of one thread side by side, on SPLIT
# of DATA (default: the held-out scenes, /work/data/sim_heldout_s1 val; the suite's val is each stage's own
# in-training val at its last step), one JSON line each appended to OUT (default
# checkpoints/ab/eval_s21_full.jsonl), tagged with the data and split:
#   bash checkpoints/ab/post21full.sh
#   DATA=/work/data/sim_benchmark bash checkpoints/ab/post21full.sh          # the suite's val sequences
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
data=${DATA:-/work/data/sim_heldout_s1}
split=${SPLIT:-val}
out=${OUT:-checkpoints/ab/eval_s21_full.jsonl}
python - <<'PY'
from letvic.engine.trainer import load_model

for run, shipped in (("letvic_scale", "letvic"), ("letv", "letv")):
    trained = load_model(f"runs/ab/full18_{run}_trk/final.safetensors").cfg.tracking
    want = load_model(f"src/letvic/assets/models/{shipped}_small.safetensors").cfg.tracking
    if trained != want:
        raise SystemExit(f"full18_{run}_trk: its lifecycle is not {shipped}_small's:\n{trained}\n{want}")
PY
tmp=$(mktemp -d)
for run in letvic_scale letv; do
  python benchmarks/eval_checkpoints.py runs/ab/full18_${run}_trk/final.safetensors --data "$data" --split "$split" \
    --threads 1 --json > "$tmp/$run.json" &
done
wait
for run in letvic_scale letv; do
  python -c 'import json, sys; r = json.load(open(sys.argv[1])); r.update(data=sys.argv[2], split=sys.argv[3]); print(json.dumps(r))' \
    "$tmp/$run.json" "$data" "$split" | tee -a "$out"
done
rm -r "$tmp"
