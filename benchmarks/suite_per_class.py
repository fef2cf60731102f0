#!/usr/bin/env python
"""Per-class table of a finished ``letvic benchmark`` output: one row per model, from each model's
``OUT/track/main/<model>/<latency>ms/metrics.json`` (the suite's own evaluation; nothing is re-run).

    python benchmarks/suite_per_class.py benchmark_out              # 0 ms, the latency suite's models
    python benchmarks/suite_per_class.py bench_test --latency 300

Columns: mAP, AMOTA, AMOTP, IDS, per class detection AP / tracking AMOTA (the traffic cone is not
tracked: AP only), then car AP at the 0.5 m centre-distance threshold and car ATE (m) of the detection
file. Models without metrics are left out (the suite writes them only for rows that ran).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from letvic.suite.models import model_entries
from letvic.suite.config import Suite

TRACKED = ("car", "pedestrian", "bicycle")


def rows(out: Path, latency_ms: int) -> list[str]:
    """Markdown rows (header included) for the latency-suite models that have metrics in ``out``."""
    lines = ["| model | mAP | AMOTA | AMOTP | IDS | car AP / AMOTA | pedestrian AP / AMOTA | bicycle AP / AMOTA "
             "| cone AP | car AP@0.5 m | car ATE m |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for entry in model_entries():
        if entry.suite is not Suite.LATENCY:
            continue
        path = out / "track" / "main" / entry.name / f"{latency_ms}ms" / "metrics.json"
        if not path.is_file():
            continue
        try:
            s = json.loads(path.read_text())["summary"]
            pc, car = s["per_class"], s["detection"]["per_class"]["car"]
            cells = [f"{pc[c]['AP']:.3f} / {pc[c]['AMOTA']:.3f}" for c in TRACKED]
            lines.append(f"| {entry.display} | {s['mAP']:.3f} | {s['AMOTA']:.3f} | {s['AMOTP']:.3f} | "
                         f"{int(s['IDS'])} | {' | '.join(cells)} | {pc['traffic_cone']['AP']:.3f} | "
                         f"{car['AP_by_threshold']['0.5']:.3f} | {car['ATE']:.3f} |")
        except (KeyError, TypeError, ValueError) as exc:
            raise SystemExit(f"{path}: not a suite metrics file ({type(exc).__name__}: {exc})") from None
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", type=Path, help="a letvic benchmark --out folder")
    p.add_argument("--latency", type=int, default=0, help="latency in ms (default 0)")
    args = p.parse_args(argv)
    table = rows(args.out, args.latency)
    if len(table) == 2:
        print(f"{args.out}: no metrics of the latency suite at {args.latency} ms", file=sys.stderr)
        return 1
    print("\n".join(table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
