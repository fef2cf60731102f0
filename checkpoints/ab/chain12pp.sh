#!/usr/bin/env bash
# Round 12 (session 15), the baselines on the same data: each PointPillars reference checkpoint (shipped, 28800
# frames on the 12 train sequences) continued for the frames LET-VIC and LET-V train on the larger set in round 12
# (2000 single frames + 1200 clips x 3 frames = 5600 frames), on that set (52 train sequences), at 0.1 x its peak
# learning rate (1e-4, the rate of LET-VIC's round-12 detection stage), no warm-up, seed 12; in-training val
# (AB3DMOT, the V2X-Seq defaults) at 2800 / 5600 with the weights kept.
#   bash checkpoints/ab/chain12pp.sh vehicle|early|intermediate|late      (one per core; SRC=... a frozen copy)
set -euo pipefail
cd "$(dirname "$0")/../.."
. .venv/bin/activate
export OMP_NUM_THREADS=1
SRC=${SRC:-src}
fusion=$1
PYTHONPATH=$SRC letvic train --model pointpillars --fusion $fusion --preset small --data /work/data/sim_benchmark_x52 \
  --set threads=1 --set num_workers=1 --set checkpoint_every=500 --set log_every=100 --no-progress \
  --set max_iters=${STEPS:-5600} --set val_every=${VAL_EVERY:-2800} --set keep_val_weights=true \
  --set optim.lr=1e-4 --set optim.warmup_iters=0 --set seed=12 \
  --set init_from=${INIT_DIR:-/work/assets14}/pointpillars_small_$fusion.safetensors --out runs/ab/pp12_$fusion
