#!/usr/bin/env python
"""Can a preset overfit one 3-frame clip? The diagnostic behind docs/model.md "Trainability".

Trains a fresh model on one clip (query drop / false-positive insertion off) and prints the clip
loss (total, classification, box) every 10 steps, then the best score at inference on the first
frame. ``--data hand`` uses the hand-built clip of tests/models/test_learning.py; otherwise an SPD
root (the clip starts at position 40 of its first training sequence).

    python benchmarks/overfit_clip.py --data hand --preset small --iters 60 --lr 2e-3 [--frames 3] [KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

from letvic.models.config import preset
from letvic.models.criterion import ClipMatcher
from letvic.models.letvic import LETVIC
from letvic.models.lifecycle import Lifecycle
from letvic.overrides import apply_overrides


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default="hand", help="'hand' or an SPD root")
    ap.add_argument("--preset", default="small")
    ap.add_argument("--iters", type=int, default=60)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("overrides", nargs="*", help="model config overrides, e.g. decoder.num_layers=2")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.data == "hand":
        sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "models"))
        from test_learning import build_clip

        frames = build_clip()[: args.frames]
    else:
        from letvic.data.spd_reader import SPDDataset

        ds = SPDDataset(args.data, split="train")
        frames = ds.clip(sorted(ds.sequences())[0], 40, args.frames).frames
    cfg = preset(args.preset)
    cfg = replace(cfg, tracking=replace(cfg.tracking, train_drop_prob=0.0, train_fp_ratio=0.0))
    cfg = apply_overrides(cfg, args.overrides)
    torch.manual_seed(0)
    model = LETVIC(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=0.0)
    matcher = ClipMatcher(cfg.loss, cfg.num_classes, cfg.encoder)
    t0 = time.time()
    for it in range(args.iters):
        model.train()
        matcher.start_clip()
        state = model.initial_state()
        for f in frames:
            state = model.step(f, state, matcher).state
        loss = matcher.clip_loss()
        opt.zero_grad()
        loss.total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 35.0)
        opt.step()
        if it % 10 == 0:
            print(f"step {it:4d}  loss {loss.total.item():8.2f}  cls {loss.cls.sum().item():7.2f}  "
                  f"box {loss.box.sum().item():7.2f}  {time.time() - t0:.0f} s", flush=True)
    model.eval()
    with torch.no_grad():
        out = model.step(frames[0], model.initial_state(), Lifecycle(cfg.tracking))
    print(f"max score {float(out.scores.max()):.3f}; queries >= 0.4: {int((out.scores >= 0.4).sum())}; "
          f"GT {len(frames[0].gt)}")


if __name__ == "__main__":
    main()
