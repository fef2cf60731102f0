#!/usr/bin/env python
"""The validation curve of staged runs: mAP, AMOTA and car AP@0.5 m against frames trained, one line per model.

Each MODEL is given as ``LABEL=RUN[,RUN...]``: the run folders of its stages in order (each with the
``log.jsonl`` that ``letvic train`` writes). A stage's x axis continues where the previous one ended,
counted in frames (steps x the stage's clip length, from its ``config.json``), so a detection stage of
single frames and a tracking stage of 3-frame clips share one axis. Writes a PNG and prints the points.

    python benchmarks/plot_val_curve.py "LET-VIC=runs/letvic_small_det,runs/letvic_small_trk" \\
        "LET-V=runs/letv_small_det,runs/letv_small_trk" --out docs/plots/staged_val.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: the metrics plotted, with the val record keys they come from
METRICS = (("mAP", "mAP"), ("AMOTA", "AMOTA"), ("car AP@0.5 m", "car_AP_0.5"))


def curve(runs: list[Path]) -> list[dict]:
    """Val records of the stages in order, each with ``frames`` (cumulative frames trained) and ``stage``."""
    points, offset = [], 0
    for run in runs:
        log, cfg = run / "log.jsonl", run / "config.json"
        if not log.is_file() or not cfg.is_file():
            raise FileNotFoundError(f"{run}: needs log.jsonl and config.json (a letvic train run folder)")
        length = int(json.loads(cfg.read_text())["clips"]["length"])
        last = 0
        for line in log.read_text().splitlines():
            rec = json.loads(line)
            last = max(last, int(rec.get("step", 0)))
            if rec.get("kind") == "val":
                points.append({"stage": run.name, "step": rec["step"], "frames": offset + rec["step"] * length,
                               **{key: rec.get(key) for _, key in METRICS}})
        offset += last * length
    return points


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("models", nargs="+", metavar="LABEL=RUN[,RUN...]")
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    args = p.parse_args(argv)
    try:
        curves = {}
        for spec in args.models:
            label, sep, runs = spec.partition("=")
            if not sep or not runs:
                raise ValueError(f"{spec!r}: expected LABEL=RUN[,RUN...]")
            curves[label] = curve([Path(r) for r in runs.split(",")])
    except (OSError, ValueError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.2 * len(METRICS), 3.4))
    for ax, (title, key) in zip(axes, METRICS):
        for label, pts in curves.items():
            xs = [q["frames"] for q in pts if q[key] is not None]
            ax.plot(xs, [q[key] for q in pts if q[key] is not None], marker="o", label=label)
        ax.set_title(title)
        ax.set_xlabel("frames trained")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    for label, pts in curves.items():
        for q in pts:
            vals = " ".join(f"{t} {q[k]:.3f}" for t, k in METRICS if q[k] is not None)
            print(f"{label} {q['stage']} step {q['step']} ({q['frames']} frames): {vals}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
