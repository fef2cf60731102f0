"""Record in a second-stage checkpoint the stage it started from (``training.before``), for checkpoints
trained before the trainer recorded it, so that their steps and minutes count both stages (the suite's
Checkpoints table, docs/training.md). The tensors are copied unchanged; the file's sha256 changes,
so the suite re-tracks the model once.

    python benchmarks/record_stages.py runs/letvic_small_s2/final.safetensors runs/letvic_small/final.safetensors \\
        --out src/letvic/assets/models/letvic_small.safetensors
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from letvic.engine.checkpoint import record_earlier_stages, trained_totals
from letvic.errors import LetvicError


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", type=Path, help="the second stage's weights")
    p.add_argument("init_from", type=Path, help="the weights its run started from (the first stage's final)")
    p.add_argument("--out", type=Path, help="write here instead of in place")
    args = p.parse_args(argv)
    try:
        metadata = record_earlier_stages(args.checkpoint, args.init_from, args.out)
    except LetvicError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    steps, seconds = trained_totals(metadata)
    print(f"{args.out or args.checkpoint}: {steps} steps, {seconds / 60:.0f} min over both stages "
          f"(before: {metadata['training']['before']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
