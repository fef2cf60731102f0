#!/usr/bin/env bash
# Session 17: can the side gate (model.encoder.side_gate) learn in the detection stage, where the sides' evidence is
# learned? A paired A/B of LET-VIC's detection stage: 1000 more single frames from round 12's detection stage
# (runs/ab/det12c_letvic, the start of the shipped tracking stage), chain12.sh's detection recipe (lr 1e-4 cosine,
# no warm-up, the 52 train sequences), seed 13, in-training val at 1000 (weights kept); arm "on" with the gate (it
# starts as the mean, so both arms start as the same model), arm "off" without.
#   bash checkpoints/ab/chain13gate.sh on|off      (one per core; SRC=... a frozen copy of src)
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
SRC=${SRC:-src}
arm=$1
gate=false; [ "$arm" = on ] && gate=true
PYTHONPATH=$SRC letvic train --data /work/data/sim_benchmark_x52 --preset small --set threads=1 --set num_workers=1 \
  --set log_every=20 --set checkpoint_every=250 --no-progress \
  --set model.tracking.refresh_min_m=2 --set model.encoder.side_gate=$gate \
  --set clips.length=1 --set max_iters=${STEPS:-1000} --set val_every=${VAL_EVERY:-1000} --set keep_val_weights=true \
  --set optim.lr=1e-4 --set optim.warmup_iters=0 --set optim.backbone_lr_mult=1.0 --set seed=13 \
  --set init_from=runs/ab/det12c_letvic/final.safetensors --out runs/ab/det13_gate_$arm
