#!/bin/bash
# Issue 20's codec stage: the four codec checkpoints fine-tuned from the shipped letvic_small (one after the
# other, one thread each, niced), copied into the assets, then the bandwidth table (docs/results.md "Bandwidth").
# Run from the repository root with the venv active:  nohup bash benchmarks/codec_stage.sh > runs/codec.log 2>&1 &
# (session 11 ran the k8 stage first, resumed once with --resume; then these three and the table: runs/codec/rest.sh)
set -e
export OMP_NUM_THREADS=1
ASSETS=src/letvic/assets/models
common="--data /work/data/sim_benchmark --preset small --no-progress --set threads=1 --set num_workers=0 --set val_split= \
 --set init_from=$ASSETS/letvic_small.safetensors --set train_only_message=true --set message_init_frames=32 \
 --set model.message.quantisation=int8 --set optim.warmup_iters=20 --set log_every=5 --set checkpoint_every=50 \
 --set budget_probe_steps=10"
stage() {  # NAME OUT ARGS...: train into runs/codec/OUT, ship as NAME
  local name=$1 out=$2; shift 2
  nice -n 10 letvic train $common --out runs/codec/$out "$@"
  cp runs/codec/$out/final.safetensors $ASSETS/$name.safetensors
}
stage letvic_small_codec ft_k8 --set model.message.bottleneck_channels=8 --set optim.lr=5e-4 \
  --set max_iters=600 --set time_budget_s=1150
stage letvic_small_codec_k16 ft_k16 --set model.message.bottleneck_channels=16 --set optim.lr=5e-4 \
  --set max_iters=150 --set time_budget_s=400
stage letvic_small_codec_k4 ft_k4 --set model.message.bottleneck_channels=4 --set optim.lr=5e-4 \
  --set max_iters=150 --set time_budget_s=400
stage letvic_small_codec_sparse ft_sparse --set model.message.bottleneck_channels=8 --set optim.lr=1e-3 \
  --set model.message.sparsity_threshold=0.5 --set model.message.rate_weight=1.0 --set max_iters=200 \
  --set time_budget_s=500
nice -n 10 letvic benchmark --suite latency --models pointpillars_small_late,pointpillars_small_early --latencies 0,300 \
  --data /work/data/sim_benchmark --out runs/codec/bench --threads 1 --visual-frames 0 --bandwidth --no-progress
