#!/usr/bin/env python
"""Detection and tracking figures of LET-VIC checkpoints on one split, one line (or JSON object) each:
mAP, AMOTA, AMOTP, IDS, and the car row that docs/training.md follows (AP, AP at 0.5 / 1 / 2 / 4 m,
ATE, AOE, AVE) plus every class's AP - the same numbers as ``letvic track`` + ``letvic evaluate``.

Usage: python benchmarks/eval_checkpoints.py CKPT [CKPT ...] --data ROOT [--split val] [--latency-frames K]
       [--threads 1] [--json] [--no-infrastructure] [--set tracking.KEY=VALUE ...]

``--no-infrastructure``: every frame without its infrastructure sweep (``letvic.data.vehicle_only``), so a LET-VIC
checkpoint runs vehicle-only throughout - what it is worth with the V2X link down.
``--set`` changes the inference lifecycle (``TrackingConfig``) of every checkpoint, e.g.
``--set tracking.refresh_radius=0.5``; other keys are refused (they would not match the weights).
"""

from __future__ import annotations

import argparse
import json
import sys

import torch

from letvic.data.spd_reader import SPDDataset
from letvic.data.vehicle_only import VehicleOnly
from letvic.engine.inference import track_dataset, with_tracking_overrides
from letvic.engine.trainer import load_model
from letvic.errors import LetvicError
from letvic.eval.ground_truth import ground_truth_from_spd
from letvic.eval.metrics import evaluate_detection, evaluate_tracking, summary_json
from letvic.eval.results import results_from_predictions


def figures(checkpoint: str, dataset: SPDDataset, gt, overrides: list[str] | None = None) -> dict:
    """The figures of one checkpoint (see the module docstring), its lifecycle changed by ``overrides``."""
    run = track_dataset(with_tracking_overrides(load_model(checkpoint), overrides or []), dataset, progress=False)
    det = evaluate_detection(gt, results_from_predictions(run.detection, "detection"))
    trk = evaluate_tracking(gt, results_from_predictions(run.tracking, "tracking"))
    s = summary_json(det, trk)
    out = {"checkpoint": checkpoint, **{k: s[k] for k in ("mAP", "AMOTA", "AMOTP", "IDS")},
           "ms_per_frame": run.ms_per_frame, "AP": {n: c.ap for n, c in det.per_class.items()}}
    car = det.per_class.get("car")
    if car is not None:
        out["car"] = {"AP_by_threshold": {f"{k:g}": v for k, v in car.ap_by_threshold.items()},
                      "ATE": s["per_class"]["car"]["ATE"], "AOE": s["per_class"]["car"]["AOE"],
                      "AVE": s["per_class"]["car"].get("AVE"),
                      "AMOTA": s["per_class"]["car"].get("AMOTA")}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoints", nargs="+")
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="val")
    p.add_argument("--latency-frames", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--no-infrastructure", action="store_true",
                   help="drop every infrastructure sweep (vehicle-only inference, the V2X link down)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="tracking.KEY=VALUE",
                   help="inference lifecycle override (repeatable)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        dataset = SPDDataset(args.data, split=args.split, latency_frames=args.latency_frames)
        if args.no_infrastructure:
            dataset = VehicleOnly(dataset)
        gt = ground_truth_from_spd(args.data, args.split)
        for ckpt in args.checkpoints:
            f = figures(ckpt, dataset, gt, args.overrides)
            if args.json:
                print(json.dumps(f), flush=True)
                continue
            car = f.get("car", {})
            aps = " / ".join(f"{v:.3f}" for v in car.get("AP_by_threshold", {}).values())
            print(f"{ckpt}: mAP {f['mAP']:.3f} AMOTA {f['AMOTA'] or 0:.3f} AMOTP {f['AMOTP'] or 0:.3f} "
                  f"IDS {f['IDS'] or 0:.0f} | car AP@0.5/1/2/4 m {aps} ATE {car.get('ATE') or 0:.3f} "
                  f"AOE {car.get('AOE') or 0:.3f} AVE {car.get('AVE') or 0:.3f} AMOTA {car.get('AMOTA') or 0:.3f} | AP "
                  + " ".join(f"{n} {v:.3f}" for n, v in f["AP"].items()) + f" | {f['ms_per_frame']:.0f} ms/frame",
                  flush=True)
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
