#!/usr/bin/env python
"""Cooperative frames read per second by SPDDataset, for 60k-point PCDs on each side, on one core.

Writes a temporary SPD root (one sequence, --frames pairs, 12 labelled objects per label file) with
each PCD encoding, then times ``SPDDataset.get(i)`` over all frames (points, calibrations, labels,
GT velocity) and ``get(i, load_points=False)``. Target: >= 50 frames/s with points.

Usage: ``python benchmarks/bench_reader.py [--frames 40] [--points 60000] [--repeats 3]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from letvic.data.spd_reader import SPDDataset  # noqa: E402
from letvic.data.spd_writer import SPDWriter  # noqa: E402
from letvic.data.structures import (  # noqa: E402
    AgentFrame, AgentRole, CooperativePair, DatasetSplit, ObjectLabels, SequenceRecord,
)
from letvic.geometry.boxes import Boxes3D  # noqa: E402
from letvic.geometry.transforms import make_transform, rotation_z  # noqa: E402

NUM_OBJECTS = 12


def _labels(rng: np.random.Generator, frame: str, coop: bool) -> ObjectLabels:
    boxes = Boxes3D(rng.uniform(-40, 40, (NUM_OBJECTS, 3)), rng.uniform(0.5, 5, (NUM_OBJECTS, 3)),
                    rng.uniform(-3, 3, NUM_OBJECTS), frame=frame)
    tracks = [f"{i:06d}" for i in range(NUM_OBJECTS)]
    extra = dict(from_side=["veh_inf"] * NUM_OBJECTS, veh_track_id=tracks, inf_track_id=tracks) if coop else {}
    return ObjectLabels(boxes, spd_type=["Car"] * NUM_OBJECTS, track_id=tracks, **extra)


def make_root(root: Path, frames: int, points: int, encoding: str) -> None:
    rng = np.random.default_rng(0)
    veh, inf, pairs = [], [], []
    for k in range(frames):
        pts = rng.uniform(-60, 60, (points, 4)).astype(np.float32)
        pts[:, 2] = np.round(rng.uniform(-2.0, 1.0, points), 2)  # LiDAR-like: compressible z and intensity
        pts[:, 3] = rng.integers(0, 256, points)
        pose = make_transform(rotation_z(0.01 * k), [k * 1.0, 0.0, 0.0])
        veh.append(AgentFrame(AgentRole.VEHICLE, f"{k:06d}", "0000", 1.6e9 + 0.1 * k, pts, pose,
                              make_transform(np.eye(3), [0.5, 0, 1.6]), _labels(rng, "vehicle_lidar", False)))
        inf.append(AgentFrame(AgentRole.INFRASTRUCTURE, f"{10000 + k:06d}", "0100", 1.6e9 + 0.1 * k - 0.05,
                              pts[::-1].copy(), make_transform(rotation_z(1.0), [50, 10, 6]),
                              labels=_labels(rng, "infrastructure_lidar", False)))
        pairs.append(CooperativePair(f"{k:06d}", f"{10000 + k:06d}", (0.1, 0.2), _labels(rng, "vehicle_lidar", True)))
    with SPDWriter(root, pcd_encoding=encoding) as writer:
        writer.add_sequence(SequenceRecord("0000", "0100", veh, inf, pairs))
        writer.finish(DatasetSplit(train=["0000"]))


def frames_per_second(root: Path, load_points: bool, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        ds = SPDDataset(root)  # fresh: no warm caches between repeats
        start = time.perf_counter()
        for i in range(len(ds)):
            ds.get(i, load_points=load_points)
        best = min(best, time.perf_counter() - start)
    return len(ds) / best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--points", type=int, default=60000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"SPDDataset read speed: {args.frames} cooperative frames, {args.points} points per PCD on each side, "
          f"best of {args.repeats}, OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}")
    with tempfile.TemporaryDirectory() as tmp:
        for encoding in ("binary", "binary_compressed", "ascii"):
            root = Path(tmp) / encoding
            make_root(root, args.frames, args.points, encoding)
            fps = frames_per_second(root, True, args.repeats)
            line = f"  {encoding:<18} with points: {fps:8.1f} frames/s"
            if encoding == "binary":
                line += f"   without points: {frames_per_second(root, False, args.repeats):8.1f} frames/s"
            line += "   (target >= 50)" if encoding != "ascii" else "   (ascii is for small files only)"
            print(line)


if __name__ == "__main__":
    main()
