#!/usr/bin/env bash
# Round 12 (session 15): does more training data lift the detector on val? A paired A/B of the detection
# stage: 2000 more single frames from round 9's detection stage (checkpoints/ab/det9_<m>), lr 1e-4 cosine,
# no warm-up, seed 12, in-training val at 1000 / 2000 (weights kept) - arm a on the benchmark root (12 train
# sequences), arm b on the benchmark root with 40 more train-only sequences (52 train; the same val and test
# scenes: `letvic simulate /work/data/sim_benchmark_x52 --preset benchmark --extra-train-sequences 40`).
# Arm c is the final recipe's detection stage: arm b's data and schedule from the SHIPPED round-11 weights of each
# model (src/letvic/assets/models/<m>_small.safetensors as of session 14; round 9's LET-V detection weights were not
# kept), so that LET-VIC and LET-V have equal steps: 8000 + 1200 (round 11) + 2000 (here) + the tracking stage.
#   bash checkpoints/ab/chain12.sh letvic|letv a|b|c      (one per core; run from a frozen copy of src: SRC=...)
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
SRC=${SRC:-src}
m=$1; arm=$2
data=/work/data/sim_benchmark; [ "$arm" != a ] && data=/work/data/sim_benchmark_x52
init=checkpoints/ab/det9_$m/final.safetensors; [ "$arm" = c ] && init=${INIT_DIR:-/work/assets14}/${m}_small.safetensors
extra=(); [ "$m" = letv ] && extra=(--set model.use_infrastructure=false)
PYTHONPATH=$SRC letvic train --data $data --preset small --set threads=1 --set num_workers=1 \
  --set log_every=20 --set checkpoint_every=250 --no-progress \
  --set model.decoder.fine_bev=true --set model.decoder.heatmap_offset=true --set model.decoder.refinement=cells \
  --set model.loss.intermediate_tracked_positives=true \
  --set clips.length=1 --set max_iters=${STEPS:-2000} --set val_every=${VAL_EVERY:-1000} --set keep_val_weights=true \
  --set optim.lr=1e-4 --set optim.warmup_iters=0 --set optim.backbone_lr_mult=1.0 --set seed=12 \
  --set init_from=$init "${extra[@]}" --out runs/ab/det12${arm}_$m
