#!/usr/bin/env bash
# The staged recipe of issue 17 (docs/training.md "Recipe A/Bs"), resumably, for LET-VIC and LET-V alike:
#
#   bash benchmarks/train_staged.sh MODEL [MODEL ...]        MODEL: letvic | letv
#   nohup bash benchmarks/train_staged.sh letvic > runs/staged_letvic.log 2>&1 &     # one per core
#   nohup bash benchmarks/train_staged.sh letv   > runs/staged_letv.log 2>&1 &
#
# Stage 1 (runs/<model>_small_det): detection on single frames (clips.length=1: no tracks, every GT a
# detect-query target), pillar nets and trunk from the shipped PointPillars (vehicle) checkpoint of the
# same preset. Stage 2 (runs/<model>_small_trk): tracking on 3-frame clips from stage 1's weights at
# half the learning rate. Both stages validate every VAL_EVERY steps (the val curve of docs/training.md).
# LET-VIC and LET-V get the same steps. A killed stage resumes where it stopped when the script is
# started again (benchmarks/train_run.sh); a finished one is skipped. The script does not copy into
# the package: `cp runs/<model>_small_trk/final.safetensors src/letvic/assets/models/<model>_small.safetensors`.
#
# Session 8 ran it with the horizons cut to 6500 + 1500 steps: the detection stages are the shipped
# letvic_small / letv_small; the tracking stage at lr 5e-4 degraded both (docs/training.md "Round 5").
# The model keys below are also the `small` preset's defaults since then; they stay explicit so that a
# run started before that resumes the same model.
#
# Environment: DATA (default /work/data/sim_benchmark), RUNS (default runs), DET_STEPS (default 10000),
# TRK_STEPS (default 3000), VAL_EVERY (default 2500), BACKBONE (the PointPillars checkpoint).
set -euo pipefail

DATA=${DATA:-/work/data/sim_benchmark}
RUNS=${RUNS:-runs}
DET_STEPS=${DET_STEPS:-10000}
TRK_STEPS=${TRK_STEPS:-3000}
VAL_EVERY=${VAL_EVERY:-2500}
BACKBONE=${BACKBONE:-src/letvic/assets/models/pointpillars_small_vehicle.safetensors}
source "$(dirname "${BASH_SOURCE[0]}")/train_run.sh"

# the model options the A/Bs chose (both stages: stage 2 loads stage 1's weights into the same model):
# heatmap and decoder on the fine map, sub-cell offsets, cell-unit refinement (round 3)
MODEL_KEYS=(--set model.decoder.fine_bev=true --set model.decoder.heatmap_offset=true
            --set model.decoder.refinement=cells)
# the tracking stage's label assignment: tracked objects are detect-query positives in every decoder layer
# (round 10: the last layer for the loss only; identities follow the exclusive assignment)
TRACK_KEYS=(--set model.loss.intermediate_tracked_positives=true --set model.loss.last_layer_tracked_positives=true)

for model in "$@"; do
    case "$model" in
        letvic) extra=() ;;
        letv) extra=(--set model.use_infrastructure=false) ;;
        *) echo "unknown model $model (expected letvic or letv)" >&2; exit 2 ;;
    esac
    name="${model}_small"
    train "${name}_det" "$DATA" --preset small --set clips.length=1 --set max_iters="$DET_STEPS" \
        --set val_every="$VAL_EVERY" --set checkpoint_every=250 --set init_backbone_from="$BACKBONE" \
        "${MODEL_KEYS[@]}" "${extra[@]}"
    train "${name}_trk" "$DATA" --preset small --set max_iters="$TRK_STEPS" --set optim.lr=5e-4 \
        --set optim.warmup_iters=50 --set val_every="$VAL_EVERY" --set checkpoint_every=250 \
        --set init_from="$RUNS/${name}_det/final.safetensors" "${MODEL_KEYS[@]}" "${TRACK_KEYS[@]}" "${extra[@]}"
done
