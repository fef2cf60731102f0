#!/usr/bin/env bash
# Session 22: the re-shipped pair's lifecycle checked on the TRAIN split (all 12 train sequences of the suite's
# benchmark data; its scenes are /work/data/sim_benchmark's). The pair trained and is shipped with the lifecycles
# chosen on train for the session-16 weights; this searches the two choices that moved most in earlier searches
# (birth score x max misses) and the class-vote decay once more on the new weights. Output: checkpoints/ab/lifecycle_s22.txt
#   bash checkpoints/ab/lifecycle_s22.sh [DATA]      (default benchmark_out/data/benchmark)
#   FULL_TRAIN="letvic letv" bash checkpoints/ab/lifecycle_s22.sh /work/data/sim_benchmark_x52   (52 train sequences)
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
data=${1:-benchmark_out/data/benchmark}
out=checkpoints/ab/lifecycle_s22.txt
run() { echo; echo "\$ $*"; "$@"; } >> "$out"
if [ -n "${FULL_TRAIN:-}" ]; then
  # the trained-with against the chosen lifecycle on all 52 train sequences of the set the pair trained on
  # (DATA=/work/data/sim_benchmark_x52), appended to $out as one grid point per invocation
  ck=src/letvic/assets/models
  for m in ${FULL_TRAIN}; do
    case "$m" in
      letvic) points=("--max-misses 5 --class-vote-decay 0.8" "--max-misses 8 --class-vote-decay 0.95") ;;
      letv) points=("--max-misses 8 --class-vote-decay 0.95" "--max-misses 8 --class-vote-decay 0.8") ;;
    esac
    for point in "${points[@]}"; do
      # shellcheck disable=SC2086
      run python benchmarks/tune_lifecycle.py $ck/${m}_small.safetensors --data "$data" --sequences 52 $point
    done
  done
  exit 0
fi
if [ -z "${FOLLOW_UP:-}" ]; then
echo "# session 22: the re-shipped pair (session 21's full18 runs), all 12 train sequences of $data" > "$out"
for m in letvic letv; do
  ck=src/letvic/assets/models/${m}_small.safetensors
  run python benchmarks/tune_lifecycle.py "$ck" --data "$data" --sequences 12 --birth 0.25,0.3 --max-misses 5,8
  run python benchmarks/tune_lifecycle.py "$ck" --data "$data" --sequences 12 --class-vote-decay 0.8,0.95
done
fi
# the corners of the 2 x 2 (max misses x class-vote decay) the two one-way searches above left out
# (FOLLOW_UP=1 runs only these, appended)
ck=src/letvic/assets/models
run python benchmarks/tune_lifecycle.py $ck/letvic_small.safetensors --data "$data" --sequences 12 --max-misses 8 \
  --class-vote-decay 0.95
run python benchmarks/tune_lifecycle.py $ck/letv_small.safetensors --data "$data" --sequences 12 --max-misses 5 \
  --class-vote-decay 0.8
