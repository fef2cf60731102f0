#!/usr/bin/env python
"""Choose a LET-VIC checkpoint's inference lifecycle on its TRAIN split (letvic.engine.lifecycle_search).

Tracks the first ``--sequences`` sequences of ``--split`` once per grid point, prints a table (best
AMOTA first) and, with ``--write OUT``, a copy of the checkpoint whose metadata carries the best values.

    python benchmarks/tune_lifecycle.py runs/letvic_small_s2/final.safetensors --data /work/data/sim_benchmark \\
        --birth 0.3,0.4 --report 0.2,0.35 --miss 0.3,0.35 --max-misses 5,7 --refresh 0,0.5 --refresh-min 0,3 \\
        --refresh-score 0,1 --refresh-class 0,1 --velocity-gain 0,0.3 --duplicate 0.5 --duplicate-min 0,1 \
        --write OUT.safetensors
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from letvic.engine.lifecycle_search import search_lifecycle, with_tracking
from letvic.engine.trainer import load_model
from letvic.errors import LetvicError


def _values(text: str | None) -> list[float] | None:
    return None if text is None else [float(v) for v in text.split(",") if v.strip()]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", type=Path)
    p.add_argument("--data", required=True, type=Path)
    p.add_argument("--split", default="train", help="never the split the model is scored on (default train)")
    p.add_argument("--sequences", type=int, default=4, help="first N sequences of the split (default 4)")
    p.add_argument("--birth", help="birth_score values, comma-separated")
    p.add_argument("--report", help="report_score values")
    p.add_argument("--miss", help="miss_score values")
    p.add_argument("--max-misses", help="max_misses values")
    p.add_argument("--refresh", help="refresh_radius values (0: off)")
    p.add_argument("--refresh-min", help="refresh_min_m values (metres)")
    p.add_argument("--refresh-score", help="refresh_score values: 0 (off), 1 (on)")
    p.add_argument("--refresh-class", help="refresh_class values: 0 (off), 1 (on)")
    p.add_argument("--refresh-min-score", help="refresh_min_score values (0: miss_score)")
    p.add_argument("--refresh-from-motion", help="refresh_from_motion values: 0 (the query's box), 1 (the motion)")
    p.add_argument("--velocity-gain", help="velocity_gain values in [0, 1] (0: the head's velocity)")
    p.add_argument("--coasting-report", help="coasting_report_score values (0: off)")
    p.add_argument("--class-vote-decay", help="class_vote_decay values in [0, 1) (0: this frame's class)")
    p.add_argument("--track-classes", help="track_classes values (1: each track under its class only)")
    p.add_argument("--duplicate", help="duplicate_radius values (fractions of sqrt(l x w); 0: off)")
    p.add_argument("--duplicate-min", help="duplicate_min_m values (metres; 0: no floor)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--write", type=Path, help="write the checkpoint with the best lifecycle here")
    args = p.parse_args(argv)
    if args.split in ("val", "test"):
        print(f"warning: searching on {args.split!r}, a split the model is scored on", file=sys.stderr)
    torch.set_num_threads(args.threads)
    grid = {k: v for k, v in {"birth_score": _values(args.birth), "report_score": _values(args.report),
                              "miss_score": _values(args.miss), "max_misses": _values(args.max_misses),
                              "refresh_radius": _values(args.refresh), "refresh_min_m": _values(args.refresh_min),
                              "refresh_score": _values(args.refresh_score),
                              "refresh_class": _values(args.refresh_class),
                              "refresh_min_score": _values(args.refresh_min_score),
                              "refresh_from_motion": _values(args.refresh_from_motion),
                              "velocity_gain": _values(args.velocity_gain),
                              "coasting_report_score": _values(args.coasting_report),
                              "class_vote_decay": _values(args.class_vote_decay),
                              "track_classes": _values(args.track_classes),
                              "duplicate_radius": _values(args.duplicate),
                              "duplicate_min_m": _values(args.duplicate_min)}.items()
            if v is not None}
    try:
        model = load_model(args.checkpoint)
        trials = search_lifecycle(model, args.data, args.split, grid, args.sequences, progress=False)
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    keys = list(trials[0].values())
    print("| " + " | ".join(keys) + " | AMOTA | AMOTP | MOTA | IDS | boxes / frame | ms / frame |")
    print("|" + "---|" * (len(keys) + 6))
    for t in trials:
        print("| " + " | ".join(f"{v:g}" for v in t.values().values())
              + f" | {t.amota:.3f} | {t.amotp:.3f} | {t.mota:.3f} | {t.ids:.0f} | {t.boxes_per_frame:.1f}"
              f" | {t.ms_per_frame:.0f} |")
    if args.write:
        with_tracking(args.checkpoint, trials[0].tracking, args.write)
        print(f"{args.write}: lifecycle {trials[0].values()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
