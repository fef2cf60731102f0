#!/usr/bin/env python
"""Recall by which side saw the object: does a cooperative model find what only the roadside sees?

Each cooperative GT box of an SPD split carries ``from_side`` - labelled by the vehicle only ("veh"), the
infrastructure only ("inf") or both ("veh_inf"). For every results file given (detection or tracking format),
this prints, per class and side, the share of GT boxes inside the protocol's class range that a box of the same
class with score >= ``--score`` has within ``--radius`` metres (centre distance on the ground plane; greedy per
frame and class, best score first, one box per GT), and the share of those boxes (inside their class range)
that matched (precision).

Usage: python benchmarks/recall_by_side.py --data ROOT [--split val] [--score 0.3] [--radius 2.0] [--json]
       NAME=RESULTS.json [NAME=RESULTS.json ...]

A vehicle-only model's "inf" recall is what it finds of objects the vehicle's labels miss (occluded, or too
sparse for the vehicle's annotators); the cooperative gain is the difference to the vehicle-only model there.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from letvic.errors import LetvicError
from letvic.eval.centre_matching import match_centres
from letvic.eval.filtering import in_class_range
from letvic.eval.ground_truth import GroundTruthFrame, ground_truth_from_spd
from letvic.eval.protocol import SPD_NUSCENES_V1
from letvic.eval.results import Results, read_results

SIDES = ("veh", "inf", "veh_inf")


@dataclass
class Recall:
    """Matched / total GT per (class, side), and matched / reported boxes."""

    matched: Counter = field(default_factory=Counter)
    total: Counter = field(default_factory=Counter)
    boxes: int = 0
    boxes_matched: int = 0

    def table(self) -> dict[str, dict[str, float | int]]:
        return {f"{c}/{s}": {"recall": self.matched[(c, s)] / n, "gt": n} for (c, s), n in sorted(self.total.items())}

    @property
    def precision(self) -> float:
        return self.boxes_matched / self.boxes if self.boxes else float("nan")


def ground_truth(root: str, split: str) -> dict[str, GroundTruthFrame]:
    """Sample token -> its GT inside the protocol's class ranges (world frame)."""
    return ground_truth_from_spd(root, split, SPD_NUSCENES_V1).in_class_range(SPD_NUSCENES_V1.class_range).frames


def recall(gt: dict[str, GroundTruthFrame], results: Results, score: float, radius: float) -> Recall:
    """Greedy same-class centre matching per frame (best score first), see the module docstring; boxes outside
    their class range are left out, as the evaluation does."""
    r = Recall()
    for token, frame in gt.items():
        pred = results.samples.get(token)
        used = np.zeros(len(frame), dtype=bool)
        if pred is not None:
            keep = (pred.score >= score) & in_class_range(pred.boxes, pred.class_name, frame.ego_translation,
                                                          SPD_NUSCENES_V1.class_range)
            matched = match_centres(pred.boxes.center[keep, :2], pred.class_name[keep], pred.score[keep],
                                    frame.boxes.center[:, :2], frame.class_name, radius)
            r.boxes += len(matched)
            r.boxes_matched += int((matched >= 0).sum())
            used[matched[matched >= 0]] = True
        for c, s, u in zip(frame.class_name, frame.from_side, used):
            r.total[(c, s)] += 1
            r.matched[(c, s)] += int(u)
    return r


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", nargs="+", metavar="NAME=RESULTS.json")
    ap.add_argument("--data", required=True, help="SPD root")
    ap.add_argument("--split", default="val")
    ap.add_argument("--score", type=float, default=0.3, help="lowest score of a box that counts (default 0.3)")
    ap.add_argument("--radius", type=float, default=2.0, help="match radius in metres (default 2.0)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        named = []
        for item in args.results:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                raise SystemExit(f"results {item!r}: expected NAME=PATH")
            named.append((name, Path(path)))
        gt = ground_truth(args.data, args.split)
        rows = {name: recall(gt, read_results(path, known_tokens=gt.keys()), args.score, args.radius)
                for name, path in named}
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({n: {"per_class_side": r.table(), "precision": r.precision} for n, r in rows.items()}))
        return 0
    keys = sorted({k for r in rows.values() for k in r.table()})
    counts = next(iter(rows.values())).table()
    print(f"recall at score >= {args.score}, {args.radius} m; GT boxes in class range ({args.split})")
    print("| model | " + " | ".join(f"{k} ({counts[k]['gt']})" for k in keys) + " | precision |")
    print("|---|" + "---|" * (len(keys) + 1))
    for name, r in rows.items():
        t = r.table()
        print(f"| {name} | " + " | ".join(f"{t[k]['recall']:.3f}" for k in keys) + f" | {r.precision:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
