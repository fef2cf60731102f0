#!/usr/bin/env bash
# Session 18: the content gate trained from the detection stage's start (not a fine-tune of a model trained with the
# mean): a detection stage of STEPS single frames (default 3000) on the 52 train sequences, pillar nets and trunk from
# the shipped vehicle PointPillars, the model keys of benchmarks/train_staged.sh, the `small` preset's learning rate
# and cosine; arm "off" (the mean of the sides, as shipped) or "content" (model.encoder.content_gate). Same seed, same
# frames; in-training val at the end. SEED (default 18) seeds the run; out runs/ab/det18_<arm> (seed 18) or
# runs/ab/det18_<arm>_s<SEED>, then TAG. Session 20: arm "scale" (model.encoder.side_scale: v + m (a * i - b * v),
# a = b = 0.5 to start) and GATE_LR=<f> (default 1: optim.gate_lr_mult, the gates' and the scale's learning-rate
# factor). One core each, side by side:
#   SRC=<frozen copy of src> [SEED=19] [GATE_LR=100] [TAG=_s20] bash checkpoints/ab/chain18det.sh off|content|scale
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
SRC=${SRC:-src}
arm=$1
content=false
scale=false
case "$arm" in
  off) ;;
  content) content=true ;;
  scale) scale=true ;;
  *) echo "arm: off, content or scale" >&2; exit 2 ;;
esac
steps=${STEPS:-3000}
seed=${SEED:-18}
out=runs/ab/det18_$arm
[ "$seed" = 18 ] || out=${out}_s$seed
out=$out${TAG:-}
PYTHONPATH=$SRC letvic train --data /work/data/sim_benchmark_x52 --preset small --set threads=1 --set num_workers=1 \
  --set log_every=50 --set checkpoint_every=250 --no-progress --set seed=$seed \
  --set clips.length=1 --set max_iters=$steps --set val_every=$steps \
  --set init_backbone_from=src/letvic/assets/models/pointpillars_small_vehicle.safetensors \
  --set model.decoder.fine_bev=true --set model.decoder.heatmap_offset=true --set model.decoder.refinement=cells \
  --set model.tracking.refresh_min_m=2 --set model.encoder.content_gate=$content \
  --set model.encoder.side_scale=$scale --set optim.gate_lr_mult=${GATE_LR:-1} \
  --out $out
