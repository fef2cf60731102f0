"""Train LET-VIC (or LET-V), or a baseline detector (PointPillars, FFNet, V2VNet), on an SPD root; also under
``torchrun`` (DDP).

Examples:
  letvic train --preset small --data sim/benchmark --out runs/letvic_small
  letvic train --preset small --data sim/benchmark --out runs/letv_small --set model.use_infrastructure=false
  letvic train --data sim/benchmark --out runs/letvic_small --resume   # continue a killed run where it stopped
  torchrun --nproc_per_node 2 -m letvic train --preset tiny --data tests/fixtures/spd_mini --out runs/ddp
  letvic train --model pointpillars --fusion early --preset small --data sim/benchmark --out runs/pp_early
  letvic train --model ffnet --data sim/benchmark --out runs/ffnet_fusion            # FFNet stage 1
  letvic train --model ffnet --ffnet-stage flow --data sim/benchmark --out runs/ffnet_flow \
      --set init_from=runs/ffnet_fusion/final.safetensors                            # FFNet stage 2
  letvic train --model v2vnet --data sim/benchmark --out runs/v2vnet
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--model", default="letvic", choices=["letvic", "pointpillars", "ffnet", "v2vnet"],
                   help="what to train: LET-VIC / LET-V, or a baseline detector: PointPillars, FFNet, V2VNet "
                        "(default letvic)")
    p.add_argument("--fusion", default=None, choices=["vehicle", "early", "intermediate", "late"],
                   help="PointPillars only: how the infrastructure is used (default vehicle)")
    p.add_argument("--ffnet-stage", default=None, choices=["fusion", "flow"],
                   help="FFNet only: stage 1 'fusion' (the detector, default) or stage 2 'flow' (the feature-flow "
                        "generator alone, self-supervised; start it from stage 1 with --set init_from=...)")
    p.add_argument("--preset", default="small",
                   help="model preset: paper, small, tiny for letvic; small, tiny for the baselines (default small)")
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

    if args.fusion is not None and args.model != "pointpillars":
        raise ConfigError("--fusion applies to --model pointpillars only (LET-VIC fuses by design; "
                          "LET-V: --set model.use_infrastructure=false)")
    if args.ffnet_stage is not None and args.model != "ffnet":
        raise ConfigError("--ffnet-stage applies to --model ffnet only")
    if args.model == "ffnet":
        stage = args.ffnet_stage or "fusion"
        out = Path(args.out or f"runs/ffnet_{stage}_{args.preset}")
        cfg = TrainConfig.for_ffnet(args.preset, stage, args.overrides)
    elif args.model == "v2vnet":
        out = Path(args.out or f"runs/v2vnet_{args.preset}")
        cfg = TrainConfig.for_v2vnet(args.preset, args.overrides)
    elif args.model == "pointpillars":
        fusion = args.fusion or "vehicle"
        out = Path(args.out or f"runs/pointpillars_{fusion}_{args.preset}")
        cfg = TrainConfig.for_pointpillars(args.preset, fusion, args.overrides)
    else:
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
