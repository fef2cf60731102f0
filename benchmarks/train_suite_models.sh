#!/usr/bin/env bash
# Train the benchmark suite's checkpoints (docs/benchmark.md "Reference checkpoints"), resumably.
#
#   bash benchmarks/train_suite_models.sh LANE [LANE ...]     LANE: pointpillars-a pointpillars-b cec-a cec-b sparse
#
# Every model gets the CPU budget of the shipped LET-VIC `small` model (94 min at one thread). The CEC
# variants repeat its two stages step for step (1667 steps, then 1515 from its weights at half the
# learning rate: the step counts its time budgets gave), so that they differ from it - the `global`
# row - in the CEC mode only. The sparse models use its two time budgets (6000 s, then 2400 s; capped at
# 20 epochs of the small sparse train split), PointPillars one 5640 s run (capped at 20 epochs).
# Each run writes runs/<name>/; a run with
# a final.safetensors is skipped, one with a last checkpoint is resumed (the schedule's horizon was
# fixed when it started), so a lane killed at the end of a session continues where it stopped when it
# is started again. Run two lanes at a time on a 2-core machine, one thread each. The script does not
# copy into the package: `cp runs/<name>[_s2]/final.safetensors src/letvic/assets/models/<name>.safetensors`.
#
# Environment: DATA (default /work/data/sim_benchmark), SPARSE_DATA (default /work/data/sim_sparse,
# simulated with `letvic simulate --preset sparse` when missing), RUNS (default runs).
set -euo pipefail

DATA=${DATA:-/work/data/sim_benchmark}
SPARSE_DATA=${SPARSE_DATA:-/work/data/sim_sparse}
RUNS=${RUNS:-runs}
COMMON=(--set threads=1 --set num_workers=1 --set log_every=20 --no-progress)

# train NAME DATA ARGS...: start, resume or skip runs/NAME
train() {
    local name=$1 data=$2
    shift 2
    local out="$RUNS/$name"
    if [[ -f "$out/final.safetensors" ]]; then
        echo "[$(date +%T)] $name: finished, skipped"
        return
    fi
    if [[ -f "$out/last.safetensors" && -f "$out/config.json" ]]; then
        echo "[$(date +%T)] $name: resuming"
        letvic train --data "$data" --out "$out" --resume --no-progress >>"$out.log" 2>&1
    else
        echo "[$(date +%T)] $name: starting"
        mkdir -p "$RUNS"
        letvic train --data "$data" --out "$out" "${COMMON[@]}" "$@" >>"$out.log" 2>&1
    fi
    echo "[$(date +%T)] $name: done"
}

# letvic_two_stage NAME DATA STAGE1 STAGE2 ARGS...: stage 1 into runs/NAME, stage 2 (from its weights, at
# half the learning rate) into runs/NAME_s2; STAGE1 / STAGE2 are --set lists that size each schedule
letvic_two_stage() {
    local name=$1 data=$2 stage1=$3 stage2=$4
    shift 4
    # shellcheck disable=SC2086 # the stage lists are meant to split into words
    train "$name" "$data" --preset small $stage1 --set checkpoint_every=200 "$@"
    # shellcheck disable=SC2086
    train "${name}_s2" "$data" --preset small $stage2 --set optim.lr=5e-4 --set optim.warmup_iters=50 \
        --set checkpoint_every=200 --set init_from="$RUNS/$name/final.safetensors" "$@"
}
# the steps letvic_small's budgets gave (runs/letvic_small*/log.jsonl "budget" records)
CEC_STEPS=("--set max_iters=1667 --set time_budget_s=0" "--set max_iters=1515 --set time_budget_s=0")
BUDGETS=("--set time_budget_s=6000" "--set time_budget_s=2400")

pointpillars() {
    train "pointpillars_small_$1" "$DATA" --model pointpillars --fusion "$1" --preset small \
        --set time_budget_s=5640 --set checkpoint_every=500 --set log_every=100
}

sparse_data() {
    (
        flock 9
        if [[ ! -f "$SPARSE_DATA/.done" ]]; then
            letvic simulate "$SPARSE_DATA" --preset sparse --no-progress && touch "$SPARSE_DATA/.done"
        fi
    ) 9>"$SPARSE_DATA.lock"
}

for lane in "$@"; do
    case "$lane" in
        pointpillars-a) pointpillars vehicle; pointpillars intermediate ;;
        pointpillars-b) pointpillars early; pointpillars late ;;
        cec-a) letvic_two_stage letvic_small_cec_none "$DATA" "${CEC_STEPS[@]}" --set model.encoder.cec=none
               letvic_two_stage letvic_small_cec_predicted "$DATA" "${CEC_STEPS[@]}" --set model.encoder.cec=predicted ;;
        cec-b) letvic_two_stage letvic_small_cec_per_query "$DATA" "${CEC_STEPS[@]}" --set model.encoder.cec=per_query ;;
        sparse) sparse_data
                letvic_two_stage letv_small_sparse "$SPARSE_DATA" "${BUDGETS[@]}" --set model.use_infrastructure=false
                letvic_two_stage letvic_small_sparse "$SPARSE_DATA" "${BUDGETS[@]}" ;;
        *) echo "unknown lane $lane (expected pointpillars-a pointpillars-b cec-a cec-b sparse)" >&2; exit 2 ;;
    esac
done
