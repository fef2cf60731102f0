#!/usr/bin/env python
"""How good are a results file's car velocities? Each GT car with a velocity is matched to the nearest reported car
within ``--match-m`` metres (world frame, per sample); over the matches it prints the mean velocity error, the error
of predicting zero, the error if the ego velocity were added (a tracker working in the moving car's frame), the
median ratio of predicted to true speed and the mean cosine between them (both over GT cars faster than 1 m/s).

    python benchmarks/velocity_errors.py RESULTS.json [RESULTS.json ...] --data ROOT [--split val] [--match-m 1] [--json]

The ego velocity of a frame is the world-frame difference of the ego origins of the previous and this frame over
their time difference (the sequence's first frame has none and is skipped).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from letvic.errors import LetvicError
from letvic.eval.ground_truth import ground_truth_from_spd
from letvic.eval.results import read_results

#: GT cars slower than this (m/s) have no meaningful direction: left out of the ratio and the cosine
MOVING_M_S = 1.0


def velocity_errors(results_path: str, gt, match_m: float, class_name: str = "car") -> dict:
    """The figures of one results file (see the module docstring); ``gt`` from ``ground_truth_from_spd``."""
    results = read_results(results_path, known_tokens=gt.sample_tokens)
    ego_velocity = {}
    for tokens in gt.sequences().values():
        for a, b in zip(tokens, tokens[1:]):
            fa, fb = gt.frames[a], gt.frames[b]
            ego_velocity[b] = (fb.ego_translation[:2] - fa.ego_translation[:2]) / (fb.timestamp - fa.timestamp)
    pred, true, ego = [], [], []
    for token, frame in gt.frames.items():
        sample = results.samples.get(token)
        if sample is None or token not in ego_velocity:
            continue
        mine = sample.class_name == class_name
        if not mine.any():
            continue
        centres, velocities = sample.boxes.center[mine, :2], sample.boxes.velocity[mine]
        for i in np.flatnonzero(frame.class_name == class_name):
            v = frame.boxes.velocity[i]
            if not np.isfinite(v).all():
                continue
            d = np.linalg.norm(centres - frame.boxes.center[i, :2], axis=1)
            j = int(np.argmin(d))
            if d[j] <= match_m:
                pred.append(velocities[j]), true.append(v), ego.append(ego_velocity[token])
    if not pred:
        return {"results": results_path, "matches": 0}
    vp, vg, ve = np.array(pred), np.array(true), np.array(ego)
    speed_p, speed_g = np.linalg.norm(vp, axis=1), np.linalg.norm(vg, axis=1)
    moving = speed_g > MOVING_M_S
    cosine = (vp * vg).sum(1)[moving] / np.maximum(speed_p[moving] * speed_g[moving], 1e-9)
    return {"results": results_path, "matches": len(vp),
            "error": float(np.linalg.norm(vp - vg, axis=1).mean()),
            "error_zero": float(speed_g.mean()),
            "error_plus_ego": float(np.linalg.norm(vp + ve - vg, axis=1).mean()),
            "speed_ratio_median": float(np.median(speed_p[moving] / speed_g[moving])) if moving.any() else None,
            "cosine_mean": float(cosine.mean()) if moving.any() else None}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", nargs="+")
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="val")
    p.add_argument("--match-m", type=float, default=1.0, help="largest centre distance of a match (m, > 0)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if not args.match_m > 0:
        print(f"error: --match-m must be > 0, got {args.match_m}", file=sys.stderr)
        return 1
    try:
        gt = ground_truth_from_spd(args.data, args.split)
        for path in args.results:
            f = velocity_errors(path, gt, args.match_m)
            if args.json:
                print(json.dumps(f), flush=True)
            elif not f["matches"]:
                print(f"{path}: no car matched within {args.match_m:g} m", flush=True)
            else:
                ratio = "-" if f["speed_ratio_median"] is None else f"{f['speed_ratio_median']:.2f}"
                cosine = "-" if f["cosine_mean"] is None else f"{f['cosine_mean']:.2f}"
                print(f"{path}: {f['matches']} matches | error {f['error']:.2f} m/s, predicting zero "
                      f"{f['error_zero']:.2f}, with the ego velocity added {f['error_plus_ego']:.2f} | "
                      f"speed ratio (median) {ratio}, cosine (mean) {cosine}", flush=True)
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
