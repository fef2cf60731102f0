"""Speed of the LET-VIC model: inference ms per frame and training ms per clip step.

Default: the ``small`` preset on this CPU with ``torch.set_num_threads(2)`` (the budget the preset is
tuned for: <= 100 ms per frame). With ``--device cuda`` it also reports the peak GPU memory; use
``--preset paper --device cuda`` on a GPU for the paper-size figures.

    python benchmarks/bench_model.py [--preset small] [--device cpu] [--frames 10] [--clip-len 3]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import torch

from letvic.data.structures import CooperativeFrame, ObjectLabels
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import make_transform
from letvic.models.complexity import synthetic_frame
from letvic.models.config import preset
from letvic.models.criterion import ClipMatcher
from letvic.models.letvic import LETVIC
from letvic.models.lifecycle import Lifecycle


def make_clip(cfg, n: int, points: int, with_infrastructure: bool = True) -> list[CooperativeFrame]:
    """n synthetic frames 0.1 s apart, the ego moving at 5 m/s, 10 car labels."""
    rng = np.random.default_rng(0)
    centre = np.c_[rng.uniform(-40, 40, (10, 2)), np.full(10, -1.0)]
    frames = []
    for k in range(n):
        f = synthetic_frame(cfg, points, seed=k, with_infrastructure=with_infrastructure)
        veh = replace(f.vehicle, timestamp=0.1 * k, T_world_from_ego=make_transform(np.eye(3), [0.5 * k, 0, 0]))
        gt = ObjectLabels(Boxes3D(centre - [0.5 * k, 0, 0], np.tile([4.5, 1.9, 1.6], (10, 1)), np.zeros(10)),
                          class_name=["car"] * 10, track_id=[str(i) for i in range(10)])
        frames.append(CooperativeFrame(veh, f.infrastructure, f.T_veh_from_inf, f.latency_s, gt))
    return frames


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="small")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--frames", type=int, default=10, help="inference frames timed (after 2 warm-up frames)")
    ap.add_argument("--clip-len", type=int, default=3, help="frames per training clip step")
    ap.add_argument("--train-steps", type=int, default=3, help="training clip steps timed (after 1 warm-up)")
    ap.add_argument("--points", type=int, default=40000, help="points per side and frame")
    ap.add_argument("--bf16", action="store_true")
    ap.add_argument("--vehicle-only", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    cfg = preset(args.preset)
    if args.vehicle_only:
        cfg = cfg.vehicle_only()
    torch.manual_seed(0)
    model = LETVIC(cfg, bf16=args.bf16).to(device)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"preset {args.preset}{' (LET-V)' if args.vehicle_only else ''}, {n_params / 1e6:.2f} M parameters, "
          f"device {device}, threads {torch.get_num_threads()}, {args.points} points per side"
          + (", bf16" if args.bf16 else ""))
    frames = make_clip(cfg, args.frames + 2, args.points, cfg.use_infrastructure)

    # inference
    model.eval()
    lifecycle = Lifecycle(cfg.tracking)
    times = []
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    with torch.no_grad():
        state = model.initial_state()
        for f in frames:
            inputs = model.prepare(f, state, with_gt=False)
            sync(device)
            t = time.perf_counter()
            out = model.step(inputs, state, lifecycle)
            sync(device)
            times.append(time.perf_counter() - t)
            state = out.state
    ms = 1000 * np.array(times[2:])
    print(f"inference: {ms.mean():.1f} ms per frame (median {np.median(ms):.1f}, min {ms.min():.1f}, "
          f"{len(ms)} frames; input conversion excluded)")
    if device.type == "cuda":
        print(f"inference peak GPU memory: {torch.cuda.max_memory_allocated() / 2**30:.2f} GiB")

    # training
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=2e-4, weight_decay=0.01)
    matcher = ClipMatcher(cfg.loss, cfg.num_classes, cfg.encoder)
    clip = frames[: args.clip_len]
    steps = []
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    for it in range(args.train_steps + 1):
        sync(device)
        t = time.perf_counter()
        matcher.start_clip()
        state = model.initial_state()
        for f in clip:
            state = model.step(f, state, matcher).state
        loss = matcher.clip_loss().total
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 35.0)
        opt.step()
        sync(device)
        steps.append(time.perf_counter() - t)
    ms = 1000 * np.array(steps[1:])
    print(f"training: {ms.mean():.0f} ms per clip step of {args.clip_len} frames "
          f"({ms.mean() / args.clip_len:.0f} ms per frame; forward + backward + AdamW, {len(ms)} steps)")
    if device.type == "cuda":
        print(f"training peak GPU memory: {torch.cuda.max_memory_allocated() / 2**30:.2f} GiB")


if __name__ == "__main__":
    main()
