"""Evaluate a results file on a V2X-Seq-SPD split with the nuScenes protocol (spd-nuscenes-v1).

Detection results give mAP and TP errors (ATE, ASE, AOE, AVE) over the detection classes; tracking
results give AMOTA, AMOTP, MOTA, MOTP, IDS, FRAG, recall over the tracking classes, plus detection
metrics of the same boxes (scored with their per-box score) over the tracking classes. Prints a
per-class + mean table (or, with --json, one JSON object with mAP, AMOTA, AMOTP, MOTA, IDS,
per_class) and writes metrics.json into --out (without --out: RESULTS_STEM.metrics.json beside the results
file, so that evaluating a suite's cached results never replaces the suite's own metrics.json).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    parser.add_argument("--data", required=True, metavar="ROOT",
                        help="V2X-Seq-SPD root (vehicle-side/, infrastructure-side/, cooperative/)")
    parser.add_argument("--split", choices=("train", "val", "test"), default="val",
                        help="split whose cooperative labels are the GT (default val)")
    parser.add_argument("--results", required=True, metavar="FILE",
                        help="nuScenes-format results JSON (tracking or detection)")
    parser.add_argument("--kind", choices=("tracking", "detection"), default=None,
                        help="format of the results file (default: inferred from its entries)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="write metrics.json into DIR (default: NAME.metrics.json next to the results file "
                             "NAME.json)")
    parser.add_argument("--workers", type=number(int, at_least=1), default=None, metavar="N",
                        help="processes for the devkit's accumulations (default: the CPUs available, "
                             "at most 4); the metrics do not depend on it")


def _cpus_available() -> int:
    """CPUs this process may run on (its affinity where the OS has one, else the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def _fmt(v, spec: str = ".3f") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return format(v, spec)


def format_table(detection, tracking) -> str:
    """Per-class + mean table of detection (and tracking) metrics."""
    det_cols = ["AP", "AP@0.5", "AP@1", "AP@2", "AP@4", "ATE", "ASE", "AOE", "AVE"]
    trk_cols = ["AMOTA", "AMOTP", "MOTA", "MOTP", "RECALL", "IDS", "FRAG"] if tracking is not None else []
    header = f"{'class':<14}" + "".join(f"{c:>8}" for c in det_cols + trk_cols)
    lines = [header, "-" * len(header)]
    classes = list(detection.per_class)
    if tracking is not None:
        classes += [c for c in tracking.per_class if c not in classes]

    def trk_cells(m) -> str:
        vals = [m.amota, m.amotp, m.mota, m.motp, m.recall]
        return "".join(f"{_fmt(v):>8}" for v in vals) + "".join(f"{_fmt(v, '.0f'):>8}" for v in (m.ids, m.frag))

    for c in classes:
        d = detection.per_class.get(c)
        row = f"{c:<14}"
        if d is not None:
            aps = [d.ap] + [d.ap_by_threshold.get(t, float('nan')) for t in (0.5, 1.0, 2.0, 4.0)]
            row += "".join(f"{_fmt(v):>8}" for v in aps + [d.ate, d.ase, d.aoe, d.ave])
        else:
            row += "".join(f"{'-':>8}" for _ in det_cols)
        if tracking is not None:
            t = tracking.per_class.get(c)
            row += trk_cells(t) if t is not None else "".join(f"{'-':>8}" for _ in trk_cols)
        lines.append(row)
    mean = f"{'mean':<14}" + f"{_fmt(detection.mAP):>8}"
    ths = detection.per_class.values()
    for t in (0.5, 1.0, 2.0, 4.0):
        vals = [d.ap_by_threshold[t] for d in ths if t in d.ap_by_threshold]
        mean += f"{_fmt(sum(vals) / len(vals) if vals else float('nan')):>8}"
    mean += "".join(f"{_fmt(detection.mean_tp_error(k)):>8}" for k in ("ate", "ase", "aoe", "ave"))
    if tracking is not None:
        mean += trk_cells(tracking.mean)
    lines += ["-" * len(header), mean]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from letvic.data.precision import fixed_tree
    from letvic.data.formats import open_dataset
    from letvic.eval.ground_truth import build_ground_truth
    from letvic.eval.metrics import evaluate, summary_json
    from letvic.eval.protocol import SPD_NUSCENES_V1
    from letvic.eval.results import read_results
    from letvic.outputs import output_file

    from letvic.errors import ConfigError

    protocol = SPD_NUSCENES_V1
    workers = args.workers if args.workers is not None else min(4, _cpus_available())
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    # checked before any work: the metrics never overwrite the results file (or any other input)
    if args.out:
        out_dir = Path(args.out)
        if out_dir.exists() and not out_dir.is_dir():
            raise ConfigError(f"--out {out_dir}: is a file, not a folder")
        out_file = output_file(out_dir / "metrics.json", "--out", inputs=[args.results])
    else:
        results = Path(args.results).resolve()
        out_file = output_file(results.with_name(results.stem + ".metrics.json"),
                               "--results (NAME.metrics.json goes beside it; give --out)", inputs=[args.results])
    dataset = open_dataset(args.data, split=args.split)  # V2X-Seq-SPD or V2X-Sim 2.0
    if len(dataset) == 0:
        raise ConfigError(f"--data {args.data}: split {args.split!r} has no frames; nothing to evaluate")
    gt = build_ground_truth((dataset.get(i, load_points=False) for i in range(len(dataset))), protocol)
    results = read_results(args.results, kind=args.kind, known_tokens=gt.sample_tokens, protocol=protocol)
    detection, tracking = evaluate(gt, results, protocol, workers=workers)

    summary = summary_json(detection, tracking)
    summary.update({
        "split": args.split, "results_file": str(args.results), "results_kind": results.kind.value,
        "protocol_settings": protocol.to_json(),
        "ground_truth": {"frames": gt.stats.frames, "boxes": gt.stats.boxes,
                         "dropped_unknown_class": gt.stats.dropped_unknown_class,
                         "dropped_bad_size": gt.stats.dropped_bad_size,
                         "renamed_duplicate_track_ids": gt.stats.renamed_duplicate_track_ids},
    })
    summary = fixed_tree(summary)  # the values written and printed: letvic.data.precision
    out_file.write_text(json.dumps(summary, indent=2), encoding="utf-8")

    if detection.frames_without_results:
        print(f"letvic evaluate: warning: {detection.frames_without_results} of {detection.frames} frames "
              "have no entry in the results file (scored as frames without predictions)", file=sys.stderr)
    if args.json:
        keys = ("mAP", "AMOTA", "AMOTP", "MOTA", "IDS", "per_class")
        print(json.dumps({k: summary[k] for k in keys}))
    else:
        print(f"{protocol.name}: split {args.split}, {gt.stats.frames} frames, {gt.stats.boxes} GT boxes; "
              f"{results.kind.value} results with {results.num_boxes} boxes")
        print(format_table(detection, tracking))
        print(f"metrics written to {out_file}")
    return 0
