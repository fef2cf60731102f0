# Sourced by benchmarks/train_suite_models.sh and benchmarks/cec_large_error.sh: one resumable
# `letvic train` run, one thread, into $RUNS/NAME (its output appended to $RUNS/NAME.log).
#
#   train NAME DATA ARGS...
#
# A run with a final.safetensors is skipped; one with a last checkpoint and its config.json is resumed
# (the schedule's horizon was fixed when it started, ARGS are not read again); else it starts with ARGS.

COMMON=(--set threads=1 --set num_workers=1 --set log_every=20 --no-progress)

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
