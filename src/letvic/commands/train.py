"""Train LET-VIC (or LET-V), or the PointPillars baseline, on an SPD root; also under ``torchrun`` (DDP).

Examples:
  letvic train --preset small --data sim/benchmark --out runs/letvic_small
  letvic train --preset small --data sim/benchmark --out runs/letv_small --set model.use_infrastructure=false
  letvic train --data sim/benchmark --out runs/letvic_small --resume   # continue a killed run where it stopped
  torchrun --nproc_per_node 2 -m letvic train --preset tiny --data tests/fixtures/spd_mini --out runs/ddp
  letvic train --model pointpillars --fusion early --preset small --data sim/benchmark --out runs/pp_early
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--model", default="letvic", choices=["letvic", "pointpillars"],
                   help="what to train: LET-VIC / LET-V, or the PointPillars baseline (default letvic)")
    p.add_argument("--fusion", default=None, choices=["vehicle", "early", "intermediate", "late"],
                   help="PointPillars only: how the infrastructure is used (default vehicle)")
    p.add_argument("--preset", default="small",
                   help="model preset: paper, small, tiny for letvic; small, tiny for pointpillars (default small)")
    p.add_argument("--data", required=True, help="SPD root (real V2X-Seq-SPD or simulated)")
    p.add_argument("--out", default=None, help="run folder (default runs/<preset>)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. epochs=5, model.encoder.cec=predicted (repeatable)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--stop-after", type=number(int, at_least=0), default=None, metavar="STEPS",
                   help="checkpoint and stop after this many steps of this call (resume later)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from letvic.engine.trainer import TrainConfig, train
    from letvic.errors import ConfigError

    if args.model == "pointpillars":
        fusion = args.fusion or "vehicle"
        out = Path(args.out or f"runs/pointpillars_{fusion}_{args.preset}")
        cfg = TrainConfig.for_pointpillars(args.preset, fusion, args.overrides)
    else:
        if args.fusion is not None:
            raise ConfigError("--fusion applies to --model pointpillars only (LET-VIC fuses by design; "
                              "LET-V: --set model.use_infrastructure=false)")
        out = Path(args.out or f"runs/{args.preset}")
        cfg = TrainConfig.for_preset(args.preset, args.overrides)
    from letvic.outputs import output_dir

    output_dir(out, "--out")
    result = train(args.data, out, cfg, resume=args.resume, progress=not args.no_progress, stop_after=args.stop_after)
    last = f"{result.losses[-1]:.4f}" if result.losses else "n/a"
    print(f"trained {result.steps} steps in {result.seconds:.0f} s (this call); last loss {last}; run folder {out}")
    if result.val_metrics:
        print("validation: " + ", ".join(f"{k} {v:.3f}" for k, v in result.val_metrics.items() if v is not None))
    return 0
