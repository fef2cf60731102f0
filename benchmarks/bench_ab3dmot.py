"""Speed of the AB3DMOT tracker: frames per second at 50 detections per frame, and its parts.

A synthetic scene of ``--objects`` cars moving at constant velocity (with centre noise and 5 % of
detections dropped) is tracked for ``--frames`` frames; the figure is the tracker's frames/s (the
scene generation is not timed). Its parts are timed too: one 50 x 50 vectorised GIoU matrix and the
same matrix computed pair by pair with shapely (the usual per-pair implementation), as a ratio.

    python benchmarks/bench_ab3dmot.py [--objects 50] [--frames 200] [--world]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def scene(n_objects: int, n_frames: int, seed: int = 0):
    from letvic.baselines.ab3dmot import Detections
    from letvic.geometry import Boxes3D

    rng = np.random.default_rng(seed)
    start = rng.uniform(-50, 50, (n_objects, 2))
    heading = rng.uniform(-np.pi, np.pi, n_objects)
    speed = rng.uniform(0.0, 1.5, n_objects)  # m/frame (0-15 m/s at 10 Hz)
    size = np.c_[rng.uniform(3.5, 5.0, n_objects), rng.uniform(1.6, 2.1, n_objects), rng.uniform(1.4, 1.9, n_objects)]
    frames = []
    for k in range(n_frames):
        xy = start + k * speed[:, None] * np.c_[np.cos(heading), np.sin(heading)]
        xy = xy + rng.normal(0, 0.1, xy.shape)
        keep = rng.uniform(size=n_objects) > 0.05
        center = np.c_[xy, np.full(n_objects, -1.0)][keep]
        boxes = Boxes3D(center, size[keep], heading[keep] + rng.normal(0, 0.02, keep.sum()))
        frames.append(Detections(boxes, ["car"] * int(keep.sum()), rng.uniform(0.3, 1.0, keep.sum())))
    return frames


def giou_shapely(a, b) -> np.ndarray:
    from shapely.geometry import MultiPoint, Polygon

    ca, cb = a.corners_bev(), b.corners_bev()
    out = np.zeros((len(a), len(b)))
    for i in range(len(a)):
        pa = Polygon(ca[i])
        for j in range(len(b)):
            pb = Polygon(cb[j])
            lo = max(a.center[i, 2] - a.size[i, 2] / 2, b.center[j, 2] - b.size[j, 2] / 2)
            hi = min(a.center[i, 2] + a.size[i, 2] / 2, b.center[j, 2] + b.size[j, 2] / 2)
            inter = pa.intersection(pb).area * max(0.0, hi - lo)
            union = np.prod(a.size[i]) + np.prod(b.size[j]) - inter
            top = max(a.center[i, 2] + a.size[i, 2] / 2, b.center[j, 2] + b.size[j, 2] / 2)
            bottom = min(a.center[i, 2] - a.size[i, 2] / 2, b.center[j, 2] - b.size[j, 2] / 2)
            hull = MultiPoint([tuple(p) for p in np.concatenate([ca[i], cb[j]])]).convex_hull.area * (top - bottom)
            out[i, j] = inter / union - (hull - union) / hull
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=50)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--world", action="store_true", help="track in the world frame (identity poses)")
    args = parser.parse_args()

    from letvic.baselines.ab3dmot import AB3DMOT, AB3DMOTConfig, TrackingFrame, giou_3d

    frames = scene(args.objects, args.frames)
    config = AB3DMOTConfig(tracking_frame=TrackingFrame.WORLD if args.world else TrackingFrame.SENSOR)
    tracker = AB3DMOT(config)
    pose = np.eye(4)
    reported = 0
    t0 = time.perf_counter()
    for dets in frames:
        reported += len(tracker.step(dets, pose))
    elapsed = time.perf_counter() - t0
    ids = tracker.num_tracks_started
    per_frame = sum(map(len, frames)) / len(frames)
    print(f"AB3DMOT: {args.objects} objects, {args.frames} frames, {per_frame:.1f} detections/frame")
    print(f"  tracker: {args.frames / elapsed:.1f} frames/s ({1000 * elapsed / args.frames:.2f} ms/frame)")
    print(f"  tracks started: {ids} (ideal {args.objects}), reported boxes/frame: {reported / args.frames:.1f}")

    a, b = frames[0].boxes, frames[1].boxes
    reps = 20
    t0 = time.perf_counter()
    for _ in range(reps):
        fast = giou_3d(a, b)
    t_fast = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    slow = giou_shapely(a, b)
    t_slow = time.perf_counter() - t0
    print(f"  GIoU {len(a)} x {len(b)}: vectorised {1000 * t_fast:.1f} ms, shapely per pair {1000 * t_slow:.1f} ms "
          f"(x{t_slow / t_fast:.1f}), max |difference| {np.abs(fast - slow).max():.1e}")


if __name__ == "__main__":
    main()
