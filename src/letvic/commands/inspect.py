"""Summarise a V2X-Seq-SPD or V2X-Sim 2.0 root (the format is detected and printed): sequences, cooperative pairs, missing infrastructure frames, the class
histogram of the cooperative GT, point counts, and a calibration sanity check (median distance between
the vehicle-side and infrastructure-side boxes of the same objects, with and without system_error_offset).
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    parser.add_argument("root", help="dataset root: V2X-Seq-SPD (vehicle-side/, infrastructure-side/, cooperative/) "
                                     "or V2X-Sim 2.0 (<version>/ tables, sweeps/)")
    parser.add_argument("--split", choices=("train", "val", "test"), default=None,
                        help="only the sequences of this split (SPD: cooperative-split-data-spd.json; "
                             "V2X-Sim: LET-VIC's 50/20/30 scene split)")
    parser.add_argument("--latency-frames", type=number(int, at_least=0), default=0, metavar="K",
                        help="infrastructure delay in frames (default 0: synchronous pairs)")
    parser.add_argument("--latency-convention", choices=("dair", "letvic"), default="letvic",
                        help="dair: infrastructure frame id - K; letvic: the cooperative entry K entries earlier")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")


def run(args: argparse.Namespace) -> int:
    from letvic.data.inspect import inspect_dataset
    from letvic.data.latency import LatencyConvention
    from letvic.errors import ConfigError

    if args.latency_frames < 0:
        raise ConfigError(f"--latency-frames must be >= 0, got {args.latency_frames}")
    report = inspect_dataset(args.root, split=args.split, latency_frames=args.latency_frames,
                             latency_convention=LatencyConvention.parse(args.latency_convention))
    if args.json:
        print(json.dumps(report.to_json()))
    else:
        print(report.format_table())
    return 0
