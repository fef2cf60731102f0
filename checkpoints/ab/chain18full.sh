#!/usr/bin/env bash
# Session 18: the whole staged recipe again, for LET-VIC with the content gate (model.encoder.content_gate; its
# detection-stage A/B, checkpoints/ab/chain18det.sh, flipped sign between two seeds, so this was NOT run) and for
# LET-V (the gate needs a roadside: LET-V is the same model as before), the same recipe and frames for both, resumably (benchmarks/train_run.sh: a killed stage
# resumes where it stopped when the script is started again, a finished one is skipped):
#   stage 1, runs/ab/full18_<m>_det: DET_STEPS single frames (default 10000) on the 52 train sequences, pillar nets
#     and trunk from the shipped vehicle PointPillars, the `small` learning rate and cosine, val every 2500;
#   stage 2, runs/ab/full18_<m>_trk: TRK_STEPS 3-frame clips (default 1200) at lr 5e-5 after a 20-step warm-up, the
#     backbone frozen, tracked objects detect-query positives (as round 12), each model's shipped lifecycle; val
#     every 600.
# 10000 + 3 x 1200 = 13600 frames each, not counting the PointPillars backbone (the shipped pair: 17200).
# Session 21: arm "letvic_scale", LET-VIC with model.encoder.side_scale (v + m (a * i - b * v)) and
# optim.gate_lr_mult=100, the arm whose detection-stage A/B raised mAP and the cone's AP at both seeds (session 20);
# run beside "letv" (side_scale needs a roadside, so LET-V is the same model either way). Arm "letvic_mean": the
# same LET-VIC with the mean of the sides (as shipped), the control that separates the scale from the recipe.
#   SRC=<frozen copy of src> nohup bash checkpoints/ab/chain18full.sh letvic|letvic_scale|letvic_mean|letv > runs/ab/full18_<m>.log 2>&1 &
# Session 23: SEED=<s> (default 18) trains another seed of an arm into runs/ab/full18_<m>_s<s>_det / _trk.
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
export PYTHONPATH=${SRC:-src}
RUNS=runs/ab
source benchmarks/train_run.sh
m=$1
# In session 22 the small preset had side_scale=true, gate_lr_mult=100 and max_misses=8 (session 23 went back to the
# mean, x1 and 5): every arm pins what it ran with (side scale off and x1 unless the arm says otherwise, 5 misses
# for LET-VIC), so it rebuilds its committed config.json with either preset. letvic_mean gave the LET-VIC shipped
# since session 23.
before22=(--set model.encoder.side_scale=false --set optim.gate_lr_mult=1)
case "$m" in
  letvic) extra=("${before22[@]}" --set model.encoder.content_gate=true --set model.tracking.refresh_min_m=2
                 --set model.tracking.max_misses=5) ;;
  letvic_scale) extra=(--set model.encoder.side_scale=true --set optim.gate_lr_mult=100
                       --set model.tracking.refresh_min_m=2 --set model.tracking.max_misses=5) ;;
  letvic_mean) extra=("${before22[@]}" --set model.tracking.refresh_min_m=2 --set model.tracking.max_misses=5) ;;
  letv) extra=("${before22[@]}" --set model.use_infrastructure=false --set model.tracking.max_misses=8
               --set model.tracking.class_vote_decay=0.95) ;;
  *) echo "model: letvic, letvic_scale, letvic_mean or letv" >&2; exit 2 ;;
esac
data=/work/data/sim_benchmark_x52
keys=(--preset small --set model.decoder.fine_bev=true --set model.decoder.heatmap_offset=true
      --set model.decoder.refinement=cells --set model.loss.intermediate_tracked_positives=true --set seed=${SEED:-18})
run=full18_${m}${SEED:+_s$SEED}
train "${run}_det" "$data" "${keys[@]}" "${extra[@]}" --set clips.length=1 --set max_iters=${DET_STEPS:-10000} \
  --set val_every=2500 --set keep_val_weights=true --set checkpoint_every=250 \
  --set init_backbone_from=src/letvic/assets/models/pointpillars_small_vehicle.safetensors
train "${run}_trk" "$data" "${keys[@]}" "${extra[@]}" --set max_iters=${TRK_STEPS:-1200} --set optim.lr=5e-5 \
  --set optim.warmup_iters=20 --set freeze_backbone=true --set val_every=600 --set checkpoint_every=100 \
  --set init_from=$RUNS/${run}_det/final.safetensors
