#!/usr/bin/env python
"""Where one LET-VIC inference step spends its time: wall ms per frame of each top-level module.

Streams the first ``--frames`` frames of a split's first sequence through a checkpoint with its
inference lifecycle (the first ``--warmup`` frames untimed) and prints the mean ms per frame of the
whole step, of ``prepare`` (input conversion) and of each top-level module of the model (pillar nets,
trunk, BEV encoder, fine map, heatmap queries, decoder, query interaction; module forward hooks).
Figures are for the machine as it is: compare shares, not absolute times across runs. The training
step's table: ``benchmarks/profile_train.py``.

Usage: python benchmarks/profile_inference.py CKPT --data ROOT [--split val] [--frames 30] [--warmup 5]
       [--threads 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict

import torch

from letvic.data.formats import open_dataset
from letvic.engine.trainer import load_model
from letvic.errors import LetvicError
from letvic.models.lifecycle import Lifecycle


def profile(checkpoint: str, data: str, split: str, frames: int, warmup: int) -> dict[str, float]:
    """Mean ms per timed frame: ``step`` (prepare + model step), ``prepare`` and one entry per module."""
    if frames <= warmup:
        raise LetvicError(f"--frames ({frames}) must exceed --warmup ({warmup})")
    model = load_model(checkpoint)
    model.eval()
    dataset = open_dataset(data, split=split)
    sequences = dataset.sequences()
    if not sequences:
        raise LetvicError(f"{data}: split {split!r} has no sequences")
    indices = sequences[sorted(sequences)[0]][:frames]
    if len(indices) <= warmup:
        raise LetvicError(f"{data}: the first {split} sequence has {len(indices)} frames, "
                          f"not more than --warmup {warmup}")
    seconds: dict[str, float] = defaultdict(float)
    started: dict[str, float] = {}
    timing = [False]

    def hooks(name: str):
        def pre(module, args):
            started[name] = time.perf_counter()

        def post(module, args, out):
            if timing[0]:
                seconds[name] += time.perf_counter() - started[name]
        return pre, post

    for name, module in model.named_children():
        pre, post = hooks(name)
        module.register_forward_pre_hook(pre)
        module.register_forward_hook(post)
    lifecycle = Lifecycle(model.cfg.tracking)
    state = model.initial_state()
    with torch.no_grad():
        for n, index in enumerate(indices):
            frame = dataset[index]
            timing[0] = n >= warmup
            t0 = time.perf_counter()
            inputs = model.prepare(frame, state)
            t1 = time.perf_counter()
            state = model.step(inputs, state, lifecycle).state
            if timing[0]:
                seconds["prepare"] += t1 - t0
                seconds["step"] += time.perf_counter() - t0
    timed = len(indices) - warmup
    return {k: 1000.0 * v / timed for k, v in sorted(seconds.items(), key=lambda kv: -kv[1])}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="val")
    p.add_argument("--frames", type=int, default=30)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        ms = profile(args.checkpoint, args.data, args.split, args.frames, args.warmup)
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(ms))
        return 0
    total = ms["step"]
    print(f"{total:.1f} ms per frame ({args.threads} threads, {args.frames - args.warmup} frames)")
    for name, v in ms.items():
        if name != "step":
            print(f"  {name:24s} {v:7.1f} ms  {100 * v / total:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
