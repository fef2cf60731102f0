#!/usr/bin/env python
"""How much could the roadside buy on a split? A model's results with every roadside-only object made perfect.

Each cooperative GT box carries ``from_side``: labelled by the vehicle only ("veh"), the infrastructure only
("inf") or both ("veh_inf"). A vehicle-only model can hardly find the "inf" objects; a cooperative model that used
the roadside perfectly for them, and changed nothing else, would score what this script computes: for each
model's suite outputs (``detection.json`` and ``tracking.json`` of one latency, e.g.
``BENCH/track/main/letv_small/0ms``), per frame,

1. the model's boxes matched to a roadside-only GT box are taken out (matched to the frame's GT in range: greedy
   per frame and class, best score first, centre distance on the ground plane <= ``--radius``, one box per GT,
   any score);
2. every roadside-only GT box inside its class range is added as it is: score 1, the label's own velocity; in
   the tracking file under the track id the model gives that object where the vehicle sees it (the model's id
   matched to it most often, same matching, in its frames labelled "veh" or "veh_inf"), or ``oracle-<GT id>``
   where the model never holds it - so the oracle adds no identity switch where an object enters or leaves the
   vehicle's view (a box of the model's under an id the oracle takes in that frame is taken out too; where one
   model id would go to two objects of a frame, the second keeps ``oracle-<GT id>``).

The metrics (mAP over the detection classes from the detection file, AMOTA over the tracking classes from the
tracking file, spd-nuscenes-v1, as ``letvic evaluate``) of the model's own files and of the oracle files are
printed side by side, with the per-class APs. The oracle is a bound on what the roadside-only objects can add,
not on cooperation: it leaves every object the vehicle sees as the model had it (the roadside also helps there:
partly occluded or sparse objects, docs/results/s17/recall_by_side_*.md).

Usage: python benchmarks/roadside_oracle.py --data ROOT [--split val] [--radius 2.0] [--out DIR] [--json]
       NAME=SUITE_OUTPUT_DIR [NAME=SUITE_OUTPUT_DIR ...]

``--out DIR`` also writes the oracle files (``DIR/NAME/detection.json``, ``tracking.json``) at the results
files' documented precision.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from letvic.data.formats import open_dataset
from letvic.errors import LetvicError
from letvic.eval.centre_matching import match_centres
from letvic.eval.ground_truth import GroundTruthFrame, build_ground_truth
from letvic.eval.metrics import evaluate_detection, evaluate_tracking
from letvic.eval.protocol import SPD_NUSCENES_V1
from letvic.eval.results import Results, ResultKind, SampleBoxes, read_results, write_results
from letvic.geometry.boxes import Boxes3D

ROADSIDE_ONLY = "inf"


def match(sample: SampleBoxes, gt: GroundTruthFrame, radius: float) -> np.ndarray:
    """(N,) int: the GT index each of the sample's boxes is matched to, -1 for none (``match_centres``)."""
    return match_centres(sample.boxes.center[:, :2], sample.class_name, sample.score, gt.boxes.center[:, :2],
                         gt.class_name, radius)


def inherited_ids(results: Results, gt: dict[str, GroundTruthFrame], radius: float) -> dict[str, str]:
    """GT track id -> the model's track id matched to it most often in the frames the vehicle labels it."""
    votes: dict[str, Counter] = {}
    for token, frame in gt.items():
        sample = results.samples.get(token)
        if sample is None:
            continue
        for k, g in enumerate(match(sample, frame, radius)):
            if g >= 0 and frame.from_side[g] != ROADSIDE_ONLY:
                votes.setdefault(frame.track_id[g], Counter())[sample.track_id[k]] += 1
    return {t: c.most_common(1)[0][0] for t, c in votes.items()}


def _concat(a: Boxes3D, b: Boxes3D) -> Boxes3D:
    return Boxes3D(np.concatenate([a.center, b.center]), np.concatenate([a.size, b.size]),
                   np.concatenate([a.yaw, b.yaw]), np.concatenate([a.velocity, b.velocity]), frame="world")


def with_oracle(results: Results, gt: dict[str, GroundTruthFrame], radius: float) -> Results:
    """``results`` with its boxes on roadside-only objects replaced by those objects' GT boxes (score 1)."""
    tracking = results.kind is ResultKind.TRACKING
    inherit = inherited_ids(results, gt, radius) if tracking else {}
    samples = {}
    for token, full in gt.items():
        own = results.samples.get(token, SampleBoxes.empty(token))
        taken = match(own, full, radius)
        roadside_only = full.from_side == ROADSIDE_ONLY
        on_roadside_only = np.zeros(len(own), dtype=bool)
        on_roadside_only[taken >= 0] = roadside_only[taken[taken >= 0]]
        own = own.select(~on_roadside_only)
        frame = full.select(roadside_only)
        n = len(frame.class_name)
        ids = None
        if tracking:
            ids = np.array([inherit.get(t, f"oracle-{t}") for t in frame.track_id], dtype=object)
            for k in range(1, n):  # one model track inherited by two objects of a frame: the later takes its own
                if ids[k] in ids[:k]:
                    ids[k] = f"oracle-{frame.track_id[k]}"
            own = own.select(~np.isin(own.track_id, ids))
        samples[token] = SampleBoxes(
            token, _concat(own.boxes, frame.boxes), np.concatenate([own.class_name, frame.class_name]),
            np.concatenate([own.score, np.ones(n)]),
            np.concatenate([own.track_id, ids]) if tracking else None)
    return Results(results.kind, samples, results.meta)


def scores(gt, detection: Results, tracking: Results) -> dict:
    det = evaluate_detection(gt, detection, SPD_NUSCENES_V1)
    trk = evaluate_tracking(gt, tracking, SPD_NUSCENES_V1)
    return {"mAP": det.mAP, "AMOTA": trk.mean.amota,
            "AP": {c: m.ap for c, m in det.per_class.items()},
            "class_AMOTA": {c: m.amota for c, m in trk.per_class.items()}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+", metavar="NAME=SUITE_OUTPUT_DIR")
    ap.add_argument("--data", required=True, help="SPD root")
    ap.add_argument("--split", default="val")
    ap.add_argument("--radius", type=float, default=2.0, help="match radius in metres (default 2.0)")
    ap.add_argument("--out", type=Path, help="write the oracle results files into OUT/NAME/")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        named = []
        for item in args.models:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                raise SystemExit(f"model {item!r}: expected NAME=SUITE_OUTPUT_DIR")
            named.append((name, Path(path)))
        dataset = open_dataset(args.data, split=args.split)
        labels = [dataset.get(i, load_points=False) for i in range(len(dataset))]  # read once, used twice
        gt = build_ground_truth(labels, SPD_NUSCENES_V1)
        # the oracle's boxes carry the labels' own velocities, not the evaluation's finite differences
        frames = build_ground_truth(labels, SPD_NUSCENES_V1, estimate_velocity=False).in_class_range(
            SPD_NUSCENES_V1.class_range).frames
        rows = {}
        for name, folder in named:
            files = {kind: read_results(folder / f"{kind}.json", kind=kind, known_tokens=gt.sample_tokens)
                     for kind in ("detection", "tracking")}
            oracle = {kind: with_oracle(r, frames, args.radius) for kind, r in files.items()}
            if args.out is not None:
                for kind, r in oracle.items():
                    write_results(args.out / name / f"{kind}.json", r)
            rows[name] = scores(gt, files["detection"], files["tracking"])
            rows[f"{name} + roadside-only oracle"] = scores(gt, oracle["detection"], oracle["tracking"])
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    n_gt = sum(int((f.from_side == ROADSIDE_ONLY).sum()) for f in frames.values())
    if args.json:
        print(json.dumps({"split": args.split, "roadside_only_gt": n_gt, "rows": rows}))
        return 0
    det_classes = list(next(iter(rows.values()))["AP"])
    trk_classes = list(next(iter(rows.values()))["class_AMOTA"])
    print(f"{args.split}: {n_gt} roadside-only GT boxes in class range; match radius {args.radius} m")
    print("| model | mAP | AMOTA | " + " | ".join(f"{c} AP" for c in det_classes) + " | "
          + " | ".join(f"{c} AMOTA" for c in trk_classes) + " |")
    print("|---|---|---|" + "---|" * (len(det_classes) + len(trk_classes)))
    for name, r in rows.items():
        print(f"| {name} | {r['mAP']:.3f} | {r['AMOTA']:.3f} | "
              + " | ".join(f"{r['AP'][c]:.3f}" for c in det_classes) + " | "
              + " | ".join(f"{r['class_AMOTA'][c]:.3f}" for c in trk_classes) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
