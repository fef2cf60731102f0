#!/usr/bin/env python
"""What a model's boxes of one class lie on: for each reported box (score >= ``--score``, inside its class range),
the class of the nearest GT box within ``--radius`` metres (centre distance on the ground plane), or "none".

A class whose AP collapses although its objects are found (the test split's bicycles, docs/results.md) is usually
hurt by boxes of that class on objects of another one; this table says which, and how high those boxes score.

Usage: python benchmarks/box_confusion.py --data ROOT [--split val] [--classes bicycle] [--score 0.2]
       [--radius 2.0] [--json] NAME=RESULTS.json [NAME=RESULTS.json ...]

Each row: a model and a reported class; each cell: boxes on that GT class (mean score in brackets). Boxes are not
matched one to one: two boxes on one object both count for its class.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from letvic.errors import LetvicError
from letvic.eval.filtering import in_class_range
from letvic.eval.ground_truth import GroundTruthFrame, ground_truth_from_spd
from letvic.eval.protocol import SPD_NUSCENES_V1
from letvic.eval.results import Results, read_results

NONE = "none"


def ground_truth(root: str, split: str) -> dict[str, GroundTruthFrame]:
    """Sample token -> all its GT boxes (world frame; not cut to class ranges: a box beside an object just outside
    its range still lies on that object)."""
    return ground_truth_from_spd(root, split, SPD_NUSCENES_V1).frames


def confusion(gt: dict[str, GroundTruthFrame], results: Results, classes: list[str], score: float,
              radius: float) -> dict[str, dict[str, list[float]]]:
    """Reported class -> nearest GT class (or ``NONE``) -> the scores of the boxes that lie there."""
    out: dict[str, dict[str, list[float]]] = {c: defaultdict(list) for c in classes}
    for token, frame in gt.items():
        pred = results.samples.get(token)
        if pred is None:
            continue
        keep = (np.isin(pred.class_name, classes) & (pred.score >= score)
                & in_class_range(pred.boxes, pred.class_name, frame.ego_translation, SPD_NUSCENES_V1.class_range))
        gt_xy = frame.boxes.center[:, :2]
        for xy, name, s in zip(pred.boxes.center[keep, :2], pred.class_name[keep], pred.score[keep]):
            on = NONE
            if len(gt_xy):
                d = np.hypot(*(gt_xy - xy).T)
                j = int(np.argmin(d))
                if d[j] <= radius:
                    on = str(frame.class_name[j])
            out[str(name)][on].append(float(s))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", nargs="+", metavar="NAME=RESULTS.json")
    ap.add_argument("--data", required=True, help="SPD root")
    ap.add_argument("--split", default="val")
    ap.add_argument("--classes", default="bicycle", help="reported classes, comma-separated (default bicycle)")
    ap.add_argument("--score", type=float, default=0.2, help="lowest score of a box that counts (default 0.2)")
    ap.add_argument("--radius", type=float, default=2.0, help="metres to the nearest GT centre (default 2.0)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    classes = [c for c in args.classes.split(",") if c]
    unknown = sorted(set(classes) - set(SPD_NUSCENES_V1.class_range))
    if not classes:
        print("error: --classes: expected at least one class", file=sys.stderr)
        return 2
    if unknown:
        print(f"error: --classes: unknown {', '.join(unknown)} (expected some of "
              f"{', '.join(SPD_NUSCENES_V1.class_range)})", file=sys.stderr)
        return 2
    try:
        named = []
        for item in args.results:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                raise SystemExit(f"results {item!r}: expected NAME=PATH")
            named.append((name, Path(path)))
        gt = ground_truth(args.data, args.split)
        rows = {name: confusion(gt, read_results(path, known_tokens=gt.keys()), classes, args.score, args.radius)
                for name, path in named}
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({n: {c: {on: {"boxes": len(v), "mean_score": float(np.mean(v))} for on, v in t.items()}
                              for c, t in r.items()} for n, r in rows.items()}))
        return 0
    cols = [*SPD_NUSCENES_V1.class_range, NONE]
    print(f"boxes with score >= {args.score} by the class of the nearest GT within {args.radius} m ({args.split}); "
          "mean score in brackets")
    print("| model | reported class | " + " | ".join(f"on {c}" for c in cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for name, r in rows.items():
        for c, t in r.items():
            cells = [f"{len(t[on])} ({np.mean(t[on]):.2f})" if t.get(on) else "0" for on in cols]
            print(f"| {name} | {c} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
