#!/usr/bin/env bash
# Round 12 (session 15), the tracking stage: 1200 3-frame clips (round 10 + 11's 300 + 900 in one cosine) at lr 5e-5
# after a 20-step warm-up, the backbone frozen, from round 12's detection stage on the larger training set
# (runs/ab/det12c_<m>: from the shipped round-11 weights), on that set (52 train sequences); in-training val at 600 / 1200 with the shipped lifecycle
# of each model (chosen on train: LET-VIC refreshes from a 2 m floor, LET-V keeps 8 misses).
#   bash checkpoints/ab/chain12trk.sh letvic|letv      (one per core; run from a frozen copy of src: SRC=...)
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
SRC=${SRC:-src}
m=$1
extra=(--set model.tracking.refresh_min_m=2)
[ "$m" = letv ] && extra=(--set model.use_infrastructure=false --set model.tracking.max_misses=8 \
                          --set model.tracking.class_vote_decay=0.95)
PYTHONPATH=$SRC letvic train --data /work/data/sim_benchmark_x52 --preset small --set threads=1 --set num_workers=1 \
  --set log_every=20 --no-progress --set max_iters=${STEPS:-1200} --set optim.warmup_iters=20 --set optim.lr=5e-5 \
  --set freeze_backbone=true --set checkpoint_every=100 --set val_every=${VAL_EVERY:-600} --set seed=11 \
  --set init_from=runs/ab/det12c_$m/final.safetensors "${extra[@]}" --out runs/ab/trk12_$m
