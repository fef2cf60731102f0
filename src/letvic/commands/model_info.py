"""Print a model preset's parameters per module and its multiply-accumulates per frame, beside the paper's
30.11 M parameters and 514.86 G MACs (one cooperative frame, both sides)."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    parser.add_argument("--preset", default="paper", help="model preset: paper, small or tiny (default paper)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--no-macs", action="store_true", help="skip the MAC count (it runs one forward pass)")
    parser.add_argument("--vehicle-only", action="store_true", help="the LET-V variant (no infrastructure branch)")
    parser.add_argument("--points", type=number(int, at_least=1), default=30000, help="points per side of the synthetic frame")


def run(args: argparse.Namespace) -> int:
    import torch

    from letvic.models.complexity import PAPER_MACS, PAPER_PARAMS, count_macs, count_parameters, synthetic_frame
    from letvic.models.config import preset
    from letvic.models.letvic import LETVIC

    cfg = preset(args.preset)
    if args.vehicle_only:
        cfg = cfg.vehicle_only()
    torch.manual_seed(0)
    model = LETVIC(cfg)
    params = count_parameters(model)
    total = sum(params.values())
    macs = None
    if not args.no_macs:
        macs = count_macs(model, synthetic_frame(cfg, args.points, with_infrastructure=cfg.use_infrastructure))
    if args.json:
        out = {"preset": args.preset, "use_infrastructure": cfg.use_infrastructure, "params": total,
               "params_per_module": dict(params), "paper_params": PAPER_PARAMS, "paper_macs": PAPER_MACS}
        if macs is not None:
            out.update(macs=macs.total, macs_counted=macs.counted, macs_sampling=macs.sampling,
                       macs_per_module=macs.per_module)
        print(json.dumps(out, indent=2))
        return 0
    print(f"letvic model-info: preset {args.preset}" + (" (LET-V)" if not cfg.use_infrastructure else ""))
    print(f"{'module':40s} {'parameters':>14s}")
    for name, n in params.items():
        print(f"{name:40s} {n:14,d}")
    print(f"{'total':40s} {total:14,d}   ({total / 1e6:.2f} M; paper 30.11 M, {100 * (total / PAPER_PARAMS - 1):+.1f} %)")
    if macs is not None:
        print(f"\n{'module':40s} {'GMAC / frame':>14s}")
        for name, n in macs.per_module.items():
            print(f"{name:40s} {n / 1e9:14.2f}")
        print(f"{'total':40s} {macs.total / 1e9:14.2f}   (counted {macs.counted / 1e9:.2f} + sampling "
              f"{macs.sampling / 1e9:.2f}; paper 514.86 G)")
    return 0
