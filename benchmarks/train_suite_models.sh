#!/usr/bin/env bash
# Train the benchmark suite's checkpoints (docs/benchmark.md "Reference checkpoints"), resumably.
#
#   bash benchmarks/train_suite_models.sh LANE [LANE ...]
#
# LANE: pointpillars-a (vehicle, intermediate), pointpillars-b (early, late), main-a (letvic_small),
# main-b (letv_small), cec-a (letvic_small_cec_none, _predicted), cec-b (letvic_small_cec_per_query),
# sparse-a (letvic_small_sparse), sparse-b (letv_small_sparse), or all (every lane, longest models
# first). letvic_small_cec_global is letvic_small (GLOBAL is the default CEC mode): copy it.
# A model is trained under a lock (runs/<name>.lock): a lane skips a model another lane is training,
# so on 2 cores two processes of `all` share the work:
#   nohup bash benchmarks/train_suite_models.sh all > runs/lane_a.log 2>&1 &
#   nohup bash benchmarks/train_suite_models.sh all > runs/lane_b.log 2>&1 &
#
# Every model gets the CPU budget of the shipped LET-VIC `small` model (about 94 min at one thread).
# LET-VIC / LET-V models train in its two stages, sized in steps so that machine load cannot change
# them: a first cosine, then a second from its weights at half the learning rate - 1667 + 1515 steps
# of 3-frame clips for LET-VIC, 2527 + 2195 for LET-V (the horizons its 6000 s + 2400 s budgets gave,
# runs/letvic_small*/log.jsonl "budget" records); the CEC and sparse variants repeat their model's
# steps, so that each differs from it in one thing. PointPillars trains in one 5640 s run (capped at
# 20 epochs; late fusion: the horizon intermediate's budget gave).
#
# Each run writes runs/<name>/ (and its output to runs/<name>.log); a run with a final.safetensors is
# skipped, one with a last checkpoint is resumed (the schedule's horizon was fixed when it started), so
# a lane killed at the end of a session continues where it stopped when it is started again. The
# script does not copy into the package: `cp runs/<name>[_s2]/final.safetensors src/letvic/assets/models/<name>.safetensors`.
#
# Environment: DATA (default /work/data/sim_benchmark), SPARSE_DATA (default /work/data/sim_sparse,
# simulated with `letvic simulate --preset sparse` when missing), RUNS (default runs).
set -euo pipefail

DATA=${DATA:-/work/data/sim_benchmark}
SPARSE_DATA=${SPARSE_DATA:-/work/data/sim_sparse}
RUNS=${RUNS:-runs}
# train NAME DATA ARGS...: start, resume or skip runs/NAME
source "$(dirname "${BASH_SOURCE[0]}")/train_run.sh"

# exclusive NAME COMMAND...: run COMMAND holding runs/NAME.lock (its training processes inherit it), or
# skip it when another lane holds the lock
exclusive() {
    local name=$1 fd
    shift
    mkdir -p "$RUNS"
    exec {fd}>"$RUNS/$name.lock"
    if flock -n "$fd"; then
        "$@"
    else
        echo "[$(date +%T)] $name: another lane is training it, skipped"
    fi
    exec {fd}>&-
}

# letvic_two_stage NAME DATA STAGE1 STAGE2 ARGS...: stage 1 into runs/NAME, stage 2 (from its weights, at
# half the learning rate) into runs/NAME_s2; STAGE1 / STAGE2 are --set lists that size each schedule
letvic_two_stage() {
    exclusive "$1" _letvic_two_stage "$@"
}
_letvic_two_stage() {
    local name=$1 data=$2 stage1=$3 stage2=$4
    shift 4
    # shellcheck disable=SC2086 # the stage lists are meant to split into words
    train "$name" "$data" --preset small $stage1 --set checkpoint_every=200 "$@"
    # shellcheck disable=SC2086
    train "${name}_s2" "$data" --preset small $stage2 --set optim.lr=5e-4 --set optim.warmup_iters=50 \
        --set checkpoint_every=200 --set init_from="$RUNS/$name/final.safetensors" "$@"
}
VIC_STEPS=("--set max_iters=1667 --set time_budget_s=0" "--set max_iters=1515 --set time_budget_s=0")
V_STEPS=("--set max_iters=2527 --set time_budget_s=0" "--set max_iters=2195 --set time_budget_s=0")
LETV=(--set model.use_infrastructure=false)

# pointpillars FUSION [ARGS...]
pointpillars() {
    local fusion=$1
    shift
    exclusive "pointpillars_small_$fusion" train "pointpillars_small_$fusion" "$DATA" --model pointpillars \
        --fusion "$fusion" --preset small --set checkpoint_every=500 --set log_every=100 "$@"
}

sparse_data() {
    (
        flock 9
        if [[ ! -f "$SPARSE_DATA/.done" ]]; then
            letvic simulate "$SPARSE_DATA" --preset sparse --no-progress && touch "$SPARSE_DATA/.done"
        fi
    ) 9>"$SPARSE_DATA.lock"
}

LANES=()
for lane in "$@"; do
    if [[ "$lane" == all ]]; then
        LANES+=(main-b main-a sparse-b cec-a cec-b sparse-a pointpillars-a pointpillars-b)
    else
        LANES+=("$lane")
    fi
done
for lane in "${LANES[@]}"; do
    case "$lane" in
        pointpillars-a) pointpillars vehicle --set time_budget_s=5640
                        pointpillars intermediate --set time_budget_s=5640 ;;
        # late costs what intermediate costs per step: its horizon is the one intermediate's budget gave
        # (runs/pointpillars_small_intermediate/log.jsonl "budget"), so machine load cannot shorten it
        pointpillars-b) pointpillars early --set time_budget_s=5640
                        pointpillars late --set max_iters=27728 --set time_budget_s=0 ;;
        main-a) letvic_two_stage letvic_small "$DATA" "${VIC_STEPS[@]}" ;;
        main-b) letvic_two_stage letv_small "$DATA" "${V_STEPS[@]}" "${LETV[@]}" ;;
        cec-a) letvic_two_stage letvic_small_cec_none "$DATA" "${VIC_STEPS[@]}" --set model.encoder.cec=none
               letvic_two_stage letvic_small_cec_predicted "$DATA" "${VIC_STEPS[@]}" --set model.encoder.cec=predicted ;;
        cec-b) letvic_two_stage letvic_small_cec_per_query "$DATA" "${VIC_STEPS[@]}" --set model.encoder.cec=per_query ;;
        sparse-a) sparse_data
                  letvic_two_stage letvic_small_sparse "$SPARSE_DATA" "${VIC_STEPS[@]}" ;;
        sparse-b) sparse_data
                  letvic_two_stage letv_small_sparse "$SPARSE_DATA" "${V_STEPS[@]}" "${LETV[@]}" ;;
        *) echo "unknown lane $lane (expected pointpillars-a pointpillars-b main-a main-b cec-a cec-b sparse-a sparse-b all)" >&2; exit 2 ;;
    esac
done
