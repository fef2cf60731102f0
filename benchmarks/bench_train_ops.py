#!/usr/bin/env python
"""Forward + backward cost of three training-step pieces that session 19 changed (docs/training.md "Throughput").

1. dropout on a (1, 1600, 128) tensor (the encoder FFN's): ``letvic.ops.dropout`` against
   ``torch.nn.functional.dropout``;
2. one AdamW step over the `small` tracking stage's trainable parameters (``freeze_backbone=true``): fused
   against PyTorch's default for-loop implementation;
3. one training call of the deformable attention's grid path (4 levels 64^2..8^2, 1600 queries, 4 heads of 16,
   4 points; a linear layer after it, as in the model): this tree's ``ops/deform_attn.py`` and, with
   ``--compare-src DIR``, the one under ``DIR/letvic/ops/deform_attn.py`` (e.g. a worktree of an older commit);
   with ``--compile``, also the plain reference path (``ms_deform_attn_reference``: ``grid_sample`` per level, one
   multiply and sum) eager and under ``torch.compile`` (inductor, compiled before the timing starts).

Each figure is the minimum over ``--repeats`` interleaved repeats of the mean over ``--reps`` calls, in process CPU
time (ms): this shared host moves wall-clock rates by 20-30 % within minutes. One thread.

Usage: python benchmarks/bench_train_ops.py [--compare-src OLD_TREE/src] [--compile] [--repeats 12] [--reps 8]
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from pathlib import Path

import torch
import torch.nn.functional as F

from letvic.engine.trainer import TrainConfig, set_train_mode
from letvic.models.letvic import LETVIC
from letvic.ops import deform_attn
from letvic.ops.dropout import dropout


def _cpu_ms(fn, reps: int) -> float:
    fn()
    t = time.process_time()
    for _ in range(reps):
        fn()
    return (time.process_time() - t) / reps * 1e3


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--compare-src", type=Path, help="another tree's src/ whose deform_attn.py to time as well")
    ap.add_argument("--compile", action="store_true",
                    help="also time the reference deformable attention eager and under torch.compile")
    ap.add_argument("--repeats", type=int, default=12)
    ap.add_argument("--reps", type=int, default=8)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(0)

    x = torch.randn(1, 1600, 128, requires_grad=True)
    cases = {"dropout, letvic.ops.dropout": lambda: dropout(x, 0.1).sum().backward(),
             "dropout, torch.nn.functional.dropout": lambda: F.dropout(x, 0.1, True).sum().backward()}

    cfg = TrainConfig.for_preset("small", ["freeze_backbone=true"])
    model = LETVIC(cfg.model)
    set_train_mode(model, cfg)
    params = [p for p in model.parameters() if p.requires_grad]
    for p in params:
        p.grad = torch.randn_like(p)
    for label, fused in (("AdamW step, fused", True), ("AdamW step, for-loop", None)):
        opt = torch.optim.AdamW(params, lr=1e-5, weight_decay=0.01, fused=fused)
        cases[label] = opt.step

    shapes = torch.tensor([[64, 64], [32, 32], [16, 16], [8, 8]])
    s = int((shapes[:, 0] * shapes[:, 1]).sum())
    value = torch.randn(1, s, 4, 16, requires_grad=True)
    loc = torch.rand(1, 1600, 4, 4, 4, 2, requires_grad=True)
    weights = torch.rand(1, 1600, 4, 4, 4, requires_grad=True)
    proj = torch.nn.Linear(64, 64)
    versions = {"this tree": deform_attn}
    if args.compare_src is not None:
        versions[str(args.compare_src)] = _load(args.compare_src / "letvic/ops/deform_attn.py", "deform_attn_other")
    for label, module in versions.items():
        cases[f"deformable attention, grid path ({label})"] = (
            lambda m=module: proj(m.ms_deform_attn_grid(value, shapes, loc, weights)).sum().backward())

    if args.compile:
        compiled = torch.compile(deform_attn.ms_deform_attn_reference)
        for label, fn in (("eager", deform_attn.ms_deform_attn_reference), ("torch.compile", compiled)):
            cases[f"deformable attention, reference path, {label}"] = (
                lambda f=fn: proj(f(value, shapes, loc, weights)).sum().backward())
        start = time.perf_counter()
        cases["deformable attention, reference path, torch.compile"]()
        print(f"torch.compile: first call (compilation) {time.perf_counter() - start:.0f} s wall")

    best = {k: float("inf") for k in cases}
    for _ in range(args.repeats):
        for k, fn in cases.items():
            best[k] = min(best[k], _cpu_ms(fn, args.reps))
    print(f"| forward + backward (one thread, min of {args.repeats} x {args.reps}) | ms |\n|---|---:|")
    for k, v in best.items():
        print(f"| {k} | {v:.2f} |")


if __name__ == "__main__":
    main()
