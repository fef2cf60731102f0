"""Speed and size of the PointPillars baseline per fusion mode: parameters, inference and training ms per frame.

For each fusion mode (vehicle, early, intermediate, late) of a preset (default ``small``), on this CPU
with ``--threads`` intra-op threads (default 1):

- parameters (millions);
- inference: ``PointPillars.detect`` per frame (input conversion, pillars, trunk, head, decoding,
  rotated NMS and, for late fusion, the second side and the merge), split into the network
  forward and the post-processing;
- the worst case of the post-processing: no score threshold, so ``nms_pre`` (1000) candidates per
  side go through decoding and rotated NMS (an untrained detector scores nothing above the threshold);
- training: one frame's loss (anchor assignment included) + backward + AdamW step.

Frames: ``--data ROOT`` reads the first ``--frames`` frames of a split of an SPD root (e.g. the
simulator's ``benchmark`` preset); without it, synthetic frames with ``--points`` uniformly random
points per side and 20 car labels (a pessimistic pillar count: every pillar is occupied).

    python benchmarks/bench_pointpillars.py [--preset small] [--data ROOT --split val] [--frames 10]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import torch

from letvic.baselines.pointpillars import FusionMode, PointPillars, preset
from letvic.data.structures import ObjectLabels
from letvic.geometry.boxes import Boxes3D
from letvic.models.complexity import synthetic_frame
from letvic.models.config import small as letvic_small


def synthetic_frames(n: int, points: int) -> list:
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        f = synthetic_frame(letvic_small(), points, seed=k)
        centre = np.c_[rng.uniform(-40, 40, (20, 2)), np.full(20, -1.1)]
        gt = ObjectLabels(Boxes3D(centre, np.tile([4.5, 1.9, 1.6], (20, 1)), rng.uniform(-np.pi, np.pi, 20)),
                          class_name=["car"] * 20, track_id=[str(i) for i in range(20)])
        inf = replace(f.infrastructure, labels=gt.transform(np.linalg.inv(f.T_veh_from_inf), "infrastructure_lidar"))
        out.append(replace(f, infrastructure=inf, gt=gt))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="small", choices=["small", "tiny"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--data", default=None, help="SPD root to take frames from (default: synthetic frames)")
    ap.add_argument("--split", default="val")
    ap.add_argument("--frames", type=int, default=10, help="frames timed (after 2 warm-up frames)")
    ap.add_argument("--train-steps", type=int, default=5, help="training steps timed (after 1 warm-up)")
    ap.add_argument("--points", type=int, default=40000, help="synthetic points per side")
    ap.add_argument("--fusion", nargs="*", default=[m.value for m in FusionMode])
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    n = args.frames + 2
    if args.data:
        from letvic.data.spd_reader import SPDDataset

        ds = SPDDataset(args.data, split=args.split)
        frames = [ds[i] for i in range(0, min(len(ds), n))]
        source = f"{len(frames)} frames of {args.data} ({args.split})"
    else:
        frames = synthetic_frames(n, args.points)
        source = f"{n} synthetic frames, {args.points} points per side"
    n_veh = np.mean([f.vehicle.points.shape[0] for f in frames])
    n_gt = np.mean([len(f.gt) for f in frames])
    print(f"PointPillars preset {args.preset}, threads {torch.get_num_threads()}, {source}: "
          f"{n_veh:.0f} vehicle points and {n_gt:.1f} GT boxes per frame on average")
    print(f"{'fusion':<13}{'params M':>9}{'infer ms':>10}{'forward':>9}{'post':>7}{'boxes':>7}"
          f"{'post@' + str(preset(args.preset).nms_pre):>10}{'train ms':>10}")
    for name in args.fusion:
        torch.manual_seed(0)
        model = PointPillars(preset(args.preset, name))
        params = sum(p.numel() for p in model.parameters()) / 1e6
        model.eval()
        fwd, post, full, boxes = [], [], [], []
        with torch.no_grad():
            for f in frames:  # the parts: network forward (with input conversion), decoding + NMS per side
                t0 = time.perf_counter()
                sides = model(model.prepare(f, with_gt=False))
                t1 = time.perf_counter()
                for side in sides:
                    model.decode_side(side)
                fwd.append(t1 - t0)
                post.append(time.perf_counter() - t1)
            for f in frames:  # the whole detect (with the late-fusion transform and merge)
                t0 = time.perf_counter()
                dets = model.detect(f)
                full.append(time.perf_counter() - t0)
                boxes.append(len(dets))
            # worst case of the post-processing: no score threshold, nms_pre candidates per side
            worst, cfg = [], model.cfg
            model.cfg = replace(cfg, score_threshold=0.0)
            for f in frames:
                sides = model(model.prepare(f, with_gt=False))
                t0 = time.perf_counter()
                for side in sides:
                    model.decode_side(side)
                worst.append(time.perf_counter() - t0)
            model.cfg = cfg
        model.train()
        opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
        steps = []
        for it in range(args.train_steps + 1):
            f = frames[it % len(frames)]
            t0 = time.perf_counter()
            loss = model.loss(f).total
            opt.zero_grad()
            loss.backward()
            opt.step()
            steps.append(time.perf_counter() - t0)
        ms = lambda v: 1000 * float(np.mean(v[2:] if len(v) > 2 else v))  # noqa: E731
        print(f"{name:<13}{params:>9.3f}{ms(full):>10.1f}{ms(fwd):>9.1f}{ms(post):>7.1f}"
              f"{np.mean(boxes):>7.0f}{ms(worst):>10.1f}{1000 * np.mean(steps[1:]):>10.0f}")


if __name__ == "__main__":
    main()
