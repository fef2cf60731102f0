#!/usr/bin/env python
"""Training throughput of ``letvic train`` (clips per second) through the whole engine.

Simulates a small root with the simulator's ``demo`` preset (or uses ``--data``), then trains
``--steps`` optimiser steps of the chosen preset (3-frame clips, latency drawn from 0-3 frames,
augmentation on, data loading in a worker process) and prints clips/s measured after a warm-up.
On a GPU machine: ``python benchmarks/bench_train.py --preset paper --device cuda``.

``--nproc N`` trains with N data-parallel processes on this machine (DistributedDataParallel over
gloo, as ``torchrun --nproc_per_node N -m letvic train``; ``--threads`` threads each): every step then
trains N clips, one per process, and clips/s counts all of them.

Usage: python benchmarks/bench_train.py [--preset small] [--steps 20] [--threads 2] [--nproc 1] [--data ROOT]
       [--device cpu] [--set KEY=VALUE ...]   (TrainConfig overrides, e.g. clips.length=1 or freeze_backbone=true)

``frames_per_s`` is ``clips_per_s`` x the clip length: the figure to compare across recipes whose clips differ.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import torch
import torch.multiprocessing as mp

from letvic.engine.run_log import read_log
from letvic.engine.trainer import TrainConfig, train
from letvic.runtime.launch import free_loopback_port


def _worker(rank: int, nproc: int, port: int, data: str, out: str, cfg: TrainConfig) -> None:
    """One data-parallel process (spawned): torchrun's environment, then the same ``train`` call."""
    from letvic.engine.distributed import shutdown_distributed

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), WORLD_SIZE=str(nproc), RANK=str(rank),
                      LOCAL_RANK=str(rank))
    try:
        train(data, out, cfg, progress=False)
    finally:
        shutdown_distributed()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="small")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3, help="steps excluded from the timing")
    ap.add_argument("--threads", type=int, default=2, help="threads per process")
    ap.add_argument("--nproc", type=int, default=1, help="data-parallel processes (gloo; one clip each per step)")
    ap.add_argument("--data", default=None)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="a TrainConfig override (repeatable), applied after the benchmark's own")
    args = ap.parse_args()
    if args.nproc < 1:
        ap.error(f"--nproc must be >= 1, got {args.nproc}")
    if args.nproc > 1 and args.device != "cpu":
        ap.error("--nproc > 1 is for CPU here; on GPUs use torchrun --nproc_per_node N -m letvic train")
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(args.data) if args.data else Path(tmp) / "sim"
        if args.data is None:
            from letvic.sim.config import preset
            from letvic.sim.simulate import simulate

            simulate(data, preset("demo").replace(seconds=4.0), progress=False)
        cfg = TrainConfig.for_preset(args.preset, [
            f"max_iters={args.steps}", f"threads={args.threads}", "num_workers=1", "val_split=", "log_every=1",
            "checkpoint_every=100000", f"device={args.device}", *args.overrides])
        run = Path(tmp) / "run"
        t0 = time.perf_counter()
        if args.nproc == 1:
            train(data, run, cfg, progress=False)
        else:
            mp.start_processes(_worker, args=(args.nproc, free_loopback_port(), str(data), str(run), cfg), nprocs=args.nproc,
                               start_method="spawn")
        wall = time.perf_counter() - t0
        recs = [r for r in read_log(run / "log.jsonl") if r["kind"] == "train"]
        timed = recs[args.warmup:]
        steps_per_s = (len(timed) - 1) / (timed[-1]["time"] - timed[0]["time"]) if len(timed) > 1 else float("nan")
        rate = steps_per_s * args.nproc
        peak = torch.cuda.max_memory_allocated() / 2**30 if args.device.startswith("cuda") else None
    out = {"preset": args.preset, "device": args.device, "threads": args.threads, "nproc": args.nproc,
           "steps": args.steps, "overrides": args.overrides, "clips_per_s": rate, "s_per_clip": 1 / rate,
           "frames_per_s": rate * cfg.clips.length, "wall_s_incl_setup": wall, "cuda_peak_gib": peak}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
