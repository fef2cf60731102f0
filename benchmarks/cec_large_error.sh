#!/usr/bin/env bash
# CEC under a calibration error it was trained on (docs/results.md "Table III", second stress test).
#
#   bash benchmarks/cec_large_error.sh [STEPS]
#
# The suite's CEC models are trained where the default error, after the `system_error_offset`
# correction, is far below one BEV cell, so the error costs nothing and there is nothing to recover.
# This script asks the follow-up question: given training data with a 3x larger uncorrected error,
# does a CEC mode learn to recover what the error costs? It fine-tunes the shipped
# letvic_small_cec_<mode> of each of MODES (default: none global predicted) for the same STEPS
# (default 700) 3-frame clips each, at the suites' second-stage learning rate, on the train split of
# the large-error scenes, then runs the CEC suite on their val split, with and without error (the
# suite's error-free copy). The simulator draws each sequence's error anew (a uniform direction), so
# a fixed offset (global, per_query) can at best learn its mean; `predicted` reads the features and
# can follow it.
#
# Resumable like benchmarks/train_suite_models.sh (benchmarks/train_run.sh: a run with
# final.safetensors is skipped, one with a last checkpoint resumed). Writes runs/bigerr_<name>/, the
# fine-tuned checkpoints under the suite's names into runs/bigerr_assets/ (they are not shipped), and
# the suite's output into OUT.
#
# Environment: MODES, BIGERR (default /work/data/sim_benchmark_bigerr), CLEAN (default
# benchmark_out/data/benchmark_noerror: `letvic benchmark` simulates it), RUNS (default runs), ASSETS
# (default src/letvic/assets/models), OUT (default bench_bigerr_ft).
set -euo pipefail

STEPS=${1:-700}
read -r -a MODES <<<"${MODES:-none global predicted}"
BIGERR=${BIGERR:-/work/data/sim_benchmark_bigerr}
CLEAN=${CLEAN:-benchmark_out/data/benchmark_noerror}
RUNS=${RUNS:-runs}
ASSETS=${ASSETS:-src/letvic/assets/models}
OUT=${OUT:-bench_bigerr_ft}
OUT_ASSETS="$RUNS/bigerr_assets"
# train NAME DATA ARGS...: start, resume or skip runs/NAME
source "$(dirname "${BASH_SOURCE[0]}")/train_run.sh"

if [[ ! -d "$CLEAN" ]]; then
    echo "$CLEAN is missing: run 'letvic benchmark --suite cec --out benchmark_out' first (it simulates it)" >&2
    exit 2
fi
names=()
for mode in "${MODES[@]}"; do
    names+=("letvic_small_cec_$mode")
    if [[ ! -f "$ASSETS/letvic_small_cec_$mode.safetensors" ]]; then
        echo "$ASSETS/letvic_small_cec_$mode.safetensors is missing: train it first (benchmarks/train_suite_models.sh)" >&2
        exit 2
    fi
done
if [[ ! -f "$BIGERR/letvic_simulation.json" ]]; then
    letvic simulate "$BIGERR" --preset benchmark --calib-error-m 3 --calib-error-deg 2 \
        --system-error-fraction 0 --no-progress
fi

mkdir -p "$OUT_ASSETS"
for name in "${names[@]}"; do
    mode=${name#letvic_small_cec_}
    train "bigerr_$name" "$BIGERR" --preset small --set model.encoder.cec="$mode" \
        --set max_iters="$STEPS" --set time_budget_s=0 --set optim.lr=5e-4 --set optim.warmup_iters=50 \
        --set init_from="$ASSETS/$name.safetensors" --set checkpoint_every=200
    cp "$RUNS/bigerr_$name/final.safetensors" "$OUT_ASSETS/$name.safetensors"
done

echo "[$(date +%T)] CEC suite on $BIGERR"
letvic benchmark --suite cec --data "$BIGERR" --clean-data "$CLEAN" --latencies 0 \
    --models "$(IFS=,; echo "${names[*]}")" --assets "$OUT_ASSETS" \
    --out "$OUT" --threads 1 --visual-frames 0 --no-progress
echo "[$(date +%T)] done: $OUT/results.md"
