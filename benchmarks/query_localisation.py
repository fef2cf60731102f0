#!/usr/bin/env python
"""How well LET-VIC's track queries and detect queries place one class's objects, layer by layer.

Streams the first ``--sequences`` sequences of a split through a checkpoint with its inference lifecycle
(at most ``--frames`` frames each) and, for every query of ``--class`` scoring >= ``--min-score`` whose
last-layer centre lies within 2 m of a ground-truth object of that class, records the BEV centre error
(metres) of its input reference and after each decoder layer, split by track queries (carried from the
previous frame) and detect queries (born this frame); for track queries also the velocity error (m/s).
This is the diagnosis of docs/training.md "Track-query drift".

Usage: python benchmarks/query_localisation.py CKPT [CKPT ...] --data ROOT [--split val] [--sequences 2]
       [--frames 40] [--class car] [--min-score 0.3] [--set tracking.KEY=VALUE ...] [--threads 1]
"""

from __future__ import annotations

import argparse
import sys

import torch

from letvic.data.spd_reader import SPDDataset
from letvic.engine.inference import with_tracking_overrides
from letvic.engine.trainer import load_model
from letvic.errors import LetvicError
from letvic.models.decoder import normalized_to_metric
from letvic.models.lifecycle import Lifecycle

#: a query counts as placed on an object when its last-layer centre is this close (metres; the
#: tracking protocol's TP distance)
MATCH_M = 2.0


def localisation(checkpoint: str, dataset: SPDDataset, class_name: str, sequences: int, frames: int,
                 min_score: float, overrides: list[str]) -> dict[str, dict[str, float | list[float]]]:
    """Per query kind ("track", "detect"): ``n`` matched queries, ``mean_error_m`` [reference, layer 1,
    ..., layer L], ``median_error_m`` and ``within_0.5m`` of the last layer; "track" also ``velocity_error_mps``."""
    model = with_tracking_overrides(load_model(checkpoint), overrides)
    model.eval()
    if class_name not in model.cfg.classes:
        raise LetvicError(f"--class {class_name!r}: the model's classes are {list(model.cfg.classes)}")
    k = model.cfg.classes.index(class_name)
    lifecycle = Lifecycle(model.cfg.tracking)
    errors: dict[str, list[torch.Tensor]] = {"track": [], "detect": []}
    velocity: list[torch.Tensor] = []
    with torch.no_grad():
        for indices in list(dataset.sequences().values())[:sequences]:
            state = model.initial_state()
            for index in indices[:frames]:
                inputs = model.prepare(dataset[index], state)
                out = model.step(inputs, state, lifecycle)
                state = out.state
                gt = inputs.gt.boxes[inputs.gt.labels == k]
                chosen = (out.scores >= min_score) & (out.labels == k)
                if len(gt) == 0:
                    continue
                for kind, mask in (("track", out.is_track), ("detect", ~out.is_track)):
                    q = (chosen & mask).nonzero().flatten()
                    if q.numel() == 0:
                        continue
                    centres = out.box_codes[:, q][..., :2]  # (L, n, 2) metres
                    dist, j = torch.cdist(centres[-1], gt[:, :2]).min(1)
                    ok = dist < MATCH_M
                    ref = normalized_to_metric(out.references[0, q], model.grid)[:, :2]
                    stages = torch.cat([ref[None], centres], 0)  # (L + 1, n, 2)
                    errors[kind].append((stages - gt[j, :2][None]).norm(dim=-1)[:, ok])
                    if kind == "track":
                        velocity.append((out.boxes[q, 7:9] - gt[j, 7:9]).norm(dim=-1)[ok])
    result = {}
    for kind, parts in errors.items():
        if not parts:
            result[kind] = {"n": 0}
            continue
        e = torch.cat(parts, 1)
        result[kind] = {"n": e.shape[1], "mean_error_m": [round(float(v), 3) for v in e.mean(1)],
                        "median_error_m": round(float(e[-1].median()), 3),
                        "within_0.5m": round(float((e[-1] < 0.5).float().mean()), 3)}
    if velocity:
        result["track"]["velocity_error_mps"] = round(float(torch.cat(velocity).mean()), 3)
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoints", nargs="+")
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="val")
    p.add_argument("--sequences", type=int, default=2)
    p.add_argument("--frames", type=int, default=40, help="frames per sequence (from its start)")
    p.add_argument("--class", dest="class_name", default="car")
    p.add_argument("--min-score", type=float, default=0.3)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="tracking.KEY=VALUE")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        dataset = SPDDataset(args.data, split=args.split, latency_frames=0)
        for ckpt in args.checkpoints:
            r = localisation(ckpt, dataset, args.class_name, args.sequences, args.frames, args.min_score,
                             args.overrides)
            for kind, v in r.items():
                if not v["n"]:
                    print(f"{ckpt} {kind}: no matched queries", flush=True)
                    continue
                vel = f" | velocity error {v['velocity_error_mps']:.2f} m/s" if "velocity_error_mps" in v else ""
                print(f"{ckpt} {kind}: n {v['n']} | centre error (m) reference / layers "
                      + " / ".join(f"{x:.3f}" for x in v["mean_error_m"])
                      + f" | median {v['median_error_m']:.3f} | within 0.5 m {v['within_0.5m']:.3f}{vel}", flush=True)
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
