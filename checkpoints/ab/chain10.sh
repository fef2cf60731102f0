#!/usr/bin/env bash
cd /work/main && . .venv/bin/activate
export OMP_NUM_THREADS=1
K="--set model.decoder.fine_bev=true --set model.decoder.heatmap_offset=true --set model.decoder.refinement=cells --set model.loss.intermediate_tracked_positives=true"
C="--data /work/data/sim_benchmark --preset small --set threads=1 --set num_workers=1 --set log_every=20 --set checkpoint_every=250 --no-progress"
T="$C $K --set max_iters=300 --set optim.warmup_iters=20 --set optim.lr=5e-5 --set freeze_backbone=true --set checkpoint_every=100"
m=$1; extra=""; [ "$m" = letv ] && extra="--set model.use_infrastructure=false"
PYTHONPATH=/work/snap11/src letvic train $T --set model.loss.last_layer_tracked_positives=true --set init_from=runs/ab/det9_$m/final.safetensors $extra --out runs/ab/trk10_$m
PYTHONPATH=/work/snap11/src python benchmarks/eval_checkpoints.py runs/ab/trk10_$m/final.safetensors --data /work/data/sim_benchmark
