#!/usr/bin/env bash
# Session 16, a throughput A/B of the tracking stage: round 12's tracking stage (chain12trk.sh: 3-frame clips at
# lr 5e-5 after a 20-step warm-up, seed 11, on the 52 sequences) from LET-VIC's round-12 detection stage, 600 clips,
# with the backbone frozen (arm "backbone", as shipped) or the whole trunk and the BEV encoder frozen too (arm
# "encoder", `freeze_encoder=true`); in-training val at 600.
#   bash checkpoints/ab/chain16fe.sh backbone|encoder      (one per core; SRC=... a frozen copy)
#   STEPS=1400 VAL_EVERY=1400 TAG=_1400 bash checkpoints/ab/chain16fe.sh encoder   (the encoder arm at the backbone
#   arm's wall time: 2.4 x its clips per second)
#   MODEL=letv TAG=_letv bash checkpoints/ab/chain16fe.sh backbone   (LET-V's 600-clip stage, its round-12 extras)
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
SRC=${SRC:-src}
arm=$1
m=${MODEL:-letvic}
extra=(--set model.tracking.refresh_min_m=2)
[ "$m" = letv ] && extra=(--set model.use_infrastructure=false --set model.tracking.max_misses=8 \
                          --set model.tracking.class_vote_decay=0.95)
PYTHONPATH=$SRC letvic train --data /work/data/sim_benchmark_x52 --preset small --set threads=1 --set num_workers=1 \
  --set log_every=20 --no-progress --set max_iters=${STEPS:-600} --set optim.warmup_iters=20 --set optim.lr=5e-5 \
  --set freeze_$arm=true --set checkpoint_every=100 --set val_every=${VAL_EVERY:-600} --set seed=11 \
  --set init_from=runs/ab/det12c_$m/final.safetensors "${extra[@]}" --out runs/ab/fe16_$arm${TAG:-}
