#!/usr/bin/env bash
# Round 11 (session 12): the round-10 tracking stage continued - 900 more 3-frame clips from the shipped
# round-10 weights (init_from; same lr 5e-5, frozen backbone, the warm-up restarted, seed 11 so the clips are
# not round 10's again), LET-VIC and LET-V alike (equal steps: 8300 + 900 clips), in-training val at 450 / 900
# with the lifecycle chosen on train (refresh gated on the motion; LET-VIC with a 2 m floor; docs/training.md
# "Round 11").
#   bash checkpoints/ab/chain11.sh letvic|letv      (one per core; run from a frozen copy of src: SRC=...)
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
SRC=${SRC:-src}
m=$1; extra=(--set model.tracking.refresh_min_m=2); [ "$m" = letv ] && extra=(--set model.use_infrastructure=false --set model.tracking.report_score=0.15)
PYTHONPATH=$SRC letvic train --data /work/data/sim_benchmark --preset small --set threads=1 --set num_workers=1 \
  --set log_every=20 --no-progress --set max_iters=900 --set optim.warmup_iters=20 --set optim.lr=5e-5 \
  --set freeze_backbone=true --set checkpoint_every=100 --set val_every=450 --set seed=11 \
  --set model.tracking.refresh_from_motion=true \
  --set init_from=src/letvic/assets/models/${m}_small.safetensors "${extra[@]}" --out runs/ab/trk11_$m
