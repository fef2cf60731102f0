#!/usr/bin/env python
"""Where one LET-VIC training step spends its time: a per-phase table and torch.profiler's top operators.

Runs ``--steps`` optimiser steps of the trainer's own pieces (``ClipDataset``, ``ClipForward``, AdamW
from ``build_optimizer``, the same gradient clipping) on ``--data`` after ``--warmup`` steps, and prints

1. phases (wall ms per step, share): data loading, the forward of each top-level module of the model
   (pillar nets, trunk, BEV encoder, heatmap queries, decoder, query interaction; module forward hooks),
   the identity assignment + loss (ClipMatcher), the rest of the forward, backward, optimiser step;
2. torch.profiler's operators by self CPU time over ``--profile-steps`` further steps (``--top`` rows;
   the phase table is timed without the profiler).

Figures are for the machine as it is: compare shares, or two settings in one run, not absolute times
across runs. docs/training.md "Throughput" has the table this prints.

Usage: python benchmarks/profile_train.py --data ROOT [--preset small] [--set key=value ...] [--steps 10]
       [--threads 1] [--clip-length 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

import torch
from torch import nn

from letvic.engine.clips import ClipDataset
from letvic.engine.optim import build_optimizer
from letvic.engine.trainer import ClipForward, TrainConfig, set_train_mode
from letvic.models.letvic import LETVIC

MODULES = ("vehicle_pillars", "infrastructure_pillars", "trunk", "encoder", "heatmap_queries", "decoder",
           "query_interaction")


class PhaseTimer:
    """Wall time of named phases (perf_counter), accumulated while ``active``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.active = False
        self._open: dict[str, list[float]] = defaultdict(list)

    def start(self, name: str) -> None:
        self._open[name].append(time.perf_counter())

    def stop(self, name: str) -> None:
        t0 = self._open[name].pop()
        if self.active:
            self.seconds[name] += time.perf_counter() - t0

    def hook(self, module: nn.Module, name: str) -> None:
        module.register_forward_pre_hook(lambda *_: self.start(name))
        module.register_forward_hook(lambda *_: self.stop(name))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="SPD root (its train split)")
    ap.add_argument("--preset", default="small")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="TrainConfig overrides, as for `letvic train`")
    ap.add_argument("--steps", type=int, default=10, help="timed steps")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--clip-length", type=int, default=3)
    ap.add_argument("--profile-steps", type=int, default=3, help="steps under torch.profiler, after the timed ones")
    ap.add_argument("--by-shape", action="store_true",
                    help="the operator table grouped by input shapes as well (torch.profiler record_shapes)")
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--json", action="store_true", help="print the phases as JSON")
    ap.add_argument("--compile", action="store_true",
                    help="torch.compile the BEV encoder and the decoder (inductor; the compile time is in the warm-up)")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    cfg = TrainConfig.for_preset(args.preset, [f"clips.length={args.clip_length}", *args.overrides])
    torch.manual_seed(cfg.seed)
    model = LETVIC(cfg.model)
    forward = ClipForward(model)
    set_train_mode(model, cfg)  # freeze_backbone=true keeps the pillar nets and SECOND fixed
    if args.compile:
        model.encoder = torch.compile(model.encoder, dynamic=True)
        model.decoder = torch.compile(model.decoder, dynamic=True)
    optimizer = build_optimizer(model.named_parameters(), cfg.optim)
    dataset = ClipDataset(Path(args.data), cfg.train_split, cfg.clips, seed=cfg.seed)
    timer = PhaseTimer()
    for name in MODULES:
        module = getattr(model, name, None)
        if module is not None:
            timer.hook(module, name)
    assign = forward.matcher.assign

    def timed_assign(*a, **k):
        timer.start("assignment + loss")
        try:
            return assign(*a, **k)
        finally:
            timer.stop("assignment + loss")

    forward.matcher.assign = timed_assign
    frames, step = 0, 0

    def run(n: int) -> None:
        nonlocal frames, step
        for _ in range(n):
            timer.start("data loading")
            clip = dataset[step % len(dataset)]
            timer.stop("data loading")
            timer.start("forward (whole)")
            loss, _ = forward(clip)
            timer.stop("forward (whole)")
            timer.start("backward")
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            timer.stop("backward")
            timer.start("optimiser step")
            if cfg.optim.grad_clip > 0:
                nn.utils.clip_grad_norm_(model.parameters(), cfg.optim.grad_clip)
            optimizer.step()
            timer.stop("optimiser step")
            frames += len(clip.frames) if timer.active else 0
            step += 1

    run(args.warmup)
    timer.active, wall0 = True, time.perf_counter()
    run(args.steps)  # the phase table: no profiler running
    wall = time.perf_counter() - wall0
    timer.active = False
    prof = torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU], record_shapes=args.by_shape)
    with prof:
        run(args.profile_steps)  # the operator table (profiling slows the steps down)

    s = timer.seconds
    modules = {n: s[n] for n in MODULES if n in s}
    rest = s["forward (whole)"] - sum(modules.values()) - s["assignment + loss"]
    phases = {"data loading": s["data loading"], **modules, "assignment + loss": s["assignment + loss"],
              "rest of the forward": rest, "backward": s["backward"], "optimiser step": s["optimiser step"]}
    per_step = {k: 1000 * v / args.steps for k, v in phases.items()}
    result = {"preset": args.preset, "threads": args.threads, "clip_length": args.clip_length,
              "steps": args.steps, "clips_per_s": args.steps / wall, "frames_per_s": frames / wall,
              "ms_per_step": {k: round(v, 1) for k, v in per_step.items()}}
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{args.preset}, {args.clip_length}-frame clips, {args.threads} thread(s), {args.steps} steps: "
              f"{result['clips_per_s']:.2f} clips/s, {result['frames_per_s']:.2f} frames/s")
        print("| phase | ms / step | share |\n|---|---:|---:|")
        step_ms = 1000 * wall / args.steps
        for k, v in per_step.items():
            print(f"| {k} | {v:.1f} | {100 * v / step_ms:.0f} % |")
        print(f"| **step (wall)** | **{step_ms:.1f}** | |")
    table = prof.key_averages(group_by_input_shape=args.by_shape)
    print(table.table(sort_by="self_cpu_time_total", row_limit=args.top, max_name_column_width=40,
                      max_shapes_column_width=110))


if __name__ == "__main__":
    main()
