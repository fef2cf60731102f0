#!/usr/bin/env python
"""How far a checkpoint's side fusion has moved from the mean of the two sides (docs/training.md "Session 19").

Prints, per encoder layer, the largest |value| of every side-gate / content-gate parameter and each side
scale's mean and range, and - for a content gate - the vehicle's softmax weight over the BEV queries both sides
see in the first ``--frames`` frames of ``--split`` (quantiles over queries, heads and layers; 0.5 is the mean).

Usage: python benchmarks/fusion_weights.py CKPT [CKPT ...] --data ROOT [--split val] [--frames 5]
"""

from __future__ import annotations

import argparse
import re

import torch

from letvic.data.formats import open_dataset
from letvic.engine.optim import GATE_KEYS
from letvic.engine.trainer import load_model
from letvic.models.attention_vic import VICCrossAttention
from letvic.models.lifecycle import Lifecycle


def vehicle_weights(model, dataset, frames: int) -> torch.Tensor | None:
    """(N, M) the content gate's vehicle weight for each (query seen by both sides, layer) and head, or None."""
    captured: list[torch.Tensor] = []
    original = VICCrossAttention._combine

    def combine(self, qp, outs, masks):
        if self.content_gate is not None and len(outs) == 2:
            logits = torch.stack([self.content_gate(o) for o in outs], dim=2) + self.content_gate_bias[:2]
            captured.append(logits.float().softmax(2)[..., 0, :][masks[0] & masks[1]])
        return original(self, qp, outs, masks)

    VICCrossAttention._combine = combine
    try:
        state, lifecycle = model.initial_state(), Lifecycle(model.cfg.tracking)
        with torch.no_grad():
            for i in range(min(frames, len(dataset))):
                state = model.step(dataset[i], state, lifecycle).state
    finally:
        VICCrossAttention._combine = original
    return torch.cat(captured) if captured else None


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--data", required=True)
    ap.add_argument("--split", default="val")
    ap.add_argument("--frames", type=int, default=5)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    dataset = open_dataset(args.data, split=args.split)
    for path in args.checkpoints:
        model = load_model(path).eval()
        print(path)
        for name, value in model.state_dict().items():
            if not any(re.search(k, name) for k in GATE_KEYS):
                continue
            if name.endswith("side_scale"):
                for row, label in ((0, "b (vehicle)"), (1, "a (infrastructure)")):
                    v = value[row]
                    print(f"  {name} {label}: mean {v.mean():.3f}, range {v.min():.3f} .. {v.max():.3f}")
            else:
                print(f"  {name}: max |value| {value.abs().max():.4f}")
        w = vehicle_weights(model, dataset, args.frames)
        if w is not None:
            q = torch.quantile(w.flatten(), torch.tensor([0.01, 0.1, 0.5, 0.9, 0.99])).tolist()
            heads = ", ".join(f"{v:.2f}" for v in w.mean(0).tolist())
            print(f"  content gate, vehicle weight where both sides see ({w.shape[0]} query-layers): head means "
                  f"{heads}; quantiles 1/10/50/90/99 %: " + " / ".join(f"{v:.3f}" for v in q))


if __name__ == "__main__":
    main()
