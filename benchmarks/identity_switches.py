#!/usr/bin/env python
"""Why LET-VIC's tracks change identity: each identity switch of a checkpoint's inference, by cause and class.

Streams the first ``--sequences`` sequences of a split through the checkpoint with its inference lifecycle
(``--set tracking.KEY=VALUE`` changes it) and matches, every frame, each ground-truth object to the nearest
reported track of its class within ``--match-m`` metres (BEV centre distance; the tracking protocol's TP
distance is 2 m). The ground truth is what the model is given (``ModelInputs.gt``: every labelled object in
the vehicle's point-cloud range, not the protocol's filtered set, so ``missed`` counts more than the metric's FN).

Per class it counts: ``gt`` objects, ``matched`` (``by_track``: a track query carried from the previous frame;
``by_birth``: a detect query born this frame), ``crowded`` (two or more reported tracks within the radius),
and ``switches`` - a matched object whose track id differs from the one it last had - split by what became of
the old identity: still reported elsewhere (``old_reported``: the track drifted off and a new one was born on
the object), alive but below the report score (``old_unreported``), or dead (``old_dead``); and ``side_changed``:
the switches where the labelling side of the object (``from_side``: veh / inf / veh_inf, cooperative labels)
differs from the one at its previous match - the object entered or left what one side sees. This is the table
of docs/training.md "Round 7" (``side_changed``: session 18).

Usage: python benchmarks/identity_switches.py CKPT --data ROOT [--split val] [--sequences 1] [--match-m 2]
       [--set tracking.KEY=VALUE ...] [--threads 1] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict

import torch

from letvic.data.formats import open_dataset
from letvic.engine.inference import with_tracking_overrides
from letvic.engine.trainer import load_model
from letvic.errors import LetvicError
from letvic.models.lifecycle import Lifecycle

COLUMNS = ("gt", "matched", "by_track", "by_birth", "missed", "crowded", "switches", "old_reported",
           "old_unreported", "old_dead", "side_changed")


def identity_switches(checkpoint: str, data: str, split: str, sequences: int, match_m: float,
                      overrides: list[str]) -> dict[str, dict[str, int]]:
    """Per class name: the counts of :data:`COLUMNS` (see the module docstring)."""
    if match_m <= 0:
        raise LetvicError(f"--match-m: expected a positive distance in metres, got {match_m}")
    model = with_tracking_overrides(load_model(checkpoint), overrides)
    model.eval()
    dataset = open_dataset(data, split=split)
    lifecycle = Lifecycle(model.cfg.tracking)
    counts: dict[str, Counter] = defaultdict(Counter)
    with torch.no_grad():
        by_sequence = dataset.sequences()
        for seq in sorted(by_sequence)[:sequences]:
            state = model.initial_state()
            last_id: dict[str, int] = {}
            last_side: dict[str, str] = {}
            for index in by_sequence[seq]:
                frame = dataset[index]
                side_of = dict(zip(frame.gt.track_id.tolist(), frame.gt.from_side.tolist()))
                inputs = model.prepare(frame, state)
                out = model.step(inputs, state, lifecycle)
                state = out.state
                rep = out.report.nonzero().flatten()
                boxes, labels, ids, from_track = out.boxes[rep], out.labels[rep], out.query_ids[rep], out.is_track[rep]
                reported_ids, alive_ids = set(ids.tolist()), set(state.ids.tolist())
                gt = inputs.gt
                for g in range(len(gt.boxes)):
                    k = int(gt.labels[g])
                    c = counts[model.cfg.classes[k]]
                    c["gt"] += 1
                    same = (labels == k).nonzero().flatten()
                    dist = (boxes[same, :2] - gt.boxes[g, :2]).norm(dim=-1) if same.numel() else None
                    if dist is None or float(dist.min()) >= match_m:
                        c["missed"] += 1
                        continue
                    c["crowded"] += int((dist < match_m).sum() > 1)
                    j = int(same[dist.argmin()])
                    c["matched"] += 1
                    c["by_track" if bool(from_track[j]) else "by_birth"] += 1
                    now, key = int(ids[j]), gt.track_ids[g]
                    side = side_of.get(key, "")
                    if key in last_id and last_id[key] != now:
                        old = last_id[key]
                        c["switches"] += 1
                        c["old_reported" if old in reported_ids else "old_unreported" if old in alive_ids
                          else "old_dead"] += 1
                        c["side_changed"] += int(side != last_side.get(key, ""))
                    last_id[key] = now
                    last_side[key] = side
    return {name: {col: c[col] for col in COLUMNS} for name, c in sorted(counts.items())}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="val")
    p.add_argument("--sequences", type=int, default=1, help="first N sequences of the split (default 1)")
    p.add_argument("--match-m", type=float, default=2.0, help="match radius, metres (default 2)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="tracking.KEY=VALUE")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        table = identity_switches(args.checkpoint, args.data, args.split, args.sequences, args.match_m,
                                  args.overrides)
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(table))
        return 0
    print("| class | " + " | ".join(COLUMNS) + " |")
    print("|" + "---|" * (len(COLUMNS) + 1))
    for name, row in table.items():
        print(f"| {name} | " + " | ".join(str(row[c]) for c in COLUMNS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
