#!/usr/bin/env bash
# Session 17, A/Bs of two fusion options on round 12's tracking stage, exactly as chain16fe.sh's "backbone" arm
# (3-frame clips at lr 5e-5 after a 20-step warm-up, the backbone frozen, 600 clips on the 52 sequences, in-training
# val at 600) from LET-VIC's round-12 detection stage (the new modules start at zero, so at step 0 every arm is that
# model): arm "off" (the control; SEED=11 is chain16fe.sh backbone), "on" (model.decoder.fine_bev_infrastructure),
# "gate" (model.encoder.side_gate), "both"; and a throughput arm, "features" (freeze_features=true: the trunk and
# what the encoder's cross-attention samples are fixed too). Session 18: arm "drop" (clips.infrastructure_dropout=DROP,
# default 0.3: that share of the clips comes without its infrastructure sweeps), out runs/ab/fi17_drop<DROP>_s<seed>;
# arm "content" (model.encoder.content_gate: the side weights from what each side sampled). TAG=... suffixes the out.
# Session 19: GATE_LR=<f> (default 1) sets optim.gate_lr_mult, the gates' learning-rate factor; arm "scale"
# (model.encoder.side_scale: v + m (a * i - b * v), a = b = 0.5 to start).
#   SEED=11 bash checkpoints/ab/chain17fi.sh off|on|gate|both|features|drop|content|scale  (SRC=... a frozen copy of src)
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
SRC=${SRC:-src}
arm=$1
seed=${SEED:-11}
fine=false
gate=false
content=false
scale=false
features=false
drop=0
name=$arm
case "$arm" in
  off) ;;
  on) fine=true ;;
  gate) gate=true ;;
  both) fine=true; gate=true ;;
  features) features=true ;;
  drop) drop=${DROP:-0.3}; name=drop$drop ;;
  content) content=true ;;
  scale) scale=true ;;
  *) echo "arm: off, on, gate, both, features, drop, content or scale" >&2; exit 2 ;;
esac
PYTHONPATH=$SRC letvic train --data /work/data/sim_benchmark_x52 --preset small --set threads=1 --set num_workers=1 \
  --set log_every=20 --no-progress --set max_iters=${STEPS:-600} --set optim.warmup_iters=20 --set optim.lr=5e-5 \
  --set freeze_backbone=true --set freeze_features=$features --set checkpoint_every=100 --set val_every=${VAL_EVERY:-600} --set seed=$seed \
  --set clips.infrastructure_dropout=$drop --set model.decoder.fine_bev_infrastructure=$fine --set model.encoder.side_gate=$gate \
  --set model.encoder.content_gate=$content --set model.encoder.side_scale=$scale --set optim.gate_lr_mult=${GATE_LR:-1} \
  --set model.tracking.refresh_min_m=2 \
  --set init_from=runs/ab/det12c_letvic/final.safetensors --out runs/ab/fi17_${name}_s$seed${TAG:-}
