"""One line per training run folder: what docs/training.md's tables of the shipped models show.

For each ``RUN`` (a ``letvic train --out`` folder): steps and training minutes of that run (its
``final.safetensors`` metadata, ``training.seconds``), the mean loss of the first and of the last
``--logs`` train records, the mean ``clips_per_s`` of the last 20 train records, and the last
validation record (mAP, AMOTA, AMOTP, MOTA, IDS, ms per frame).

    python benchmarks/run_summary.py runs/letvic_small runs/letvic_small_s2 runs/letv_small runs/letv_small_s2
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from letvic.engine.checkpoint import load_weights
from letvic.engine.run_log import read_log
from letvic.errors import LetvicError


def summary(run: Path, logs: int) -> str:
    """The line of one run folder. Raises LetvicError (naming the file) when it is not a finished run."""
    log_file, final = run / "log.jsonl", run / "final.safetensors"
    if not log_file.is_file():
        raise LetvicError(f"{log_file}: not found (not a letvic train run folder)")
    records = read_log(log_file)
    train = [r for r in records if r.get("kind") == "train" and "loss" in r]
    val = [r for r in records if r.get("kind") == "val"]
    if not train:
        raise LetvicError(f"{log_file}: no train records")
    _, meta = load_weights(final)  # DataFormatError (a LetvicError) names the file when missing
    seconds = (meta.get("training") or {}).get("seconds")
    first = sum(r["loss"] for r in train[:logs]) / len(train[:logs])
    last = sum(r["loss"] for r in train[-logs:]) / len(train[-logs:])
    speed = [r["clips_per_s"] for r in train[-20:] if "clips_per_s" in r]
    parts = [f"{run.name}: steps {meta.get('step')}",
             f"{seconds / 60:.0f} min" if seconds is not None else "time not recorded",
             f"loss {first:.1f} -> {last:.1f}",
             f"clips/s {sum(speed) / len(speed):.2f}" if speed else "clips/s -"]
    if val:
        v = val[-1]
        parts.append("val " + " / ".join(f"{k} {v[k]:.3f}" for k in ("mAP", "AMOTA", "AMOTP", "MOTA") if k in v)
                     + f" / IDS {v.get('IDS', float('nan')):.0f} / ms {v.get('ms_per_frame', float('nan')):.0f}")
    return ", ".join(parts)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="run folders (letvic train --out)")
    p.add_argument("--logs", type=int, default=10, help="train records averaged at each end (default 10)")
    args = p.parse_args(argv)
    status = 0
    for run in args.runs:
        try:
            print(summary(run, max(1, args.logs)))
        except LetvicError as exc:
            print(f"error: {exc}", file=sys.stderr)
            status = 1
    return status


if __name__ == "__main__":
    raise SystemExit(main())
