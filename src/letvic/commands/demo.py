"""The main job: simulate a small cooperative scene set, track it with the shipped LET-VIC and LET-V
models, evaluate both, print the metrics, and draw the tracks (PNG frames and a GIF).

Example:
  letvic demo                       # everything into demo_out/
  letvic demo --data /data/V2X-Seq-SPD --split val --latency-frames 2 --out demo_real
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--out", default="demo_out", help="output folder (default demo_out)")
    p.add_argument("--data", default=None, help="an SPD root to use instead of simulating the demo preset")
    p.add_argument("--split", default="val", help="split to track and evaluate (default val)")
    p.add_argument("--latency-frames", type=number(int, at_least=0), default=0, help="infrastructure delay k in frames")
    p.add_argument("--letvic", default=None, help="LET-VIC checkpoint (default: the shipped model)")
    p.add_argument("--letv", default=None, help="LET-V checkpoint (default: the shipped model)")
    p.add_argument("--draw-frames", type=number(int, at_least=0), default=30, help="frames to draw (0: none)")
    p.add_argument("--seed", type=number(int, at_least=0), default=0, help="simulator seed")
    p.add_argument("--device", default="auto")
    p.add_argument("--record", default=None, metavar="FILE",
                   help="also record the first model's (LET-VIC's) run in 3-D over time: FILE.rrd (Rerun) or "
                        'FILE.mcap (Foxglove); needs pip install -e ".[viz3d]" (docs/visualisation.md)')
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from letvic.engine.demo import SHIPPED, DemoConfig, run_demo
    from letvic.outputs import output_dir

    output_dir(args.out, "--out")  # before any work: not a file, not under one
    if args.record is not None:
        from letvic.viz.record.recorder import check_recording_path

        check_recording_path(args.record, "--record")
    models = {"LET-VIC": Path(args.letvic) if args.letvic else SHIPPED["LET-VIC"],
              "LET-V": Path(args.letv) if args.letv else SHIPPED["LET-V"]}
    cfg = DemoConfig(out=Path(args.out), data=Path(args.data) if args.data else None, split=args.split,
                     models=models, latency_frames=args.latency_frames, draw_frames=args.draw_frames,
                     seed=args.seed, device=args.device, record=Path(args.record) if args.record else None)
    report = run_demo(cfg, progress=not args.no_progress)
    print(f"\ndata: {report.data}  split: {cfg.split}  latency: {100 * cfg.latency_frames} ms")
    print(report.table())
    print(f"\nwrote {cfg.out}/metrics.json, results files, {len(report.pngs)} PNG frames in {cfg.out}/frames"
          + (f", {report.gif}" if report.gif else "") + (f", {report.recording}" if report.recording else "")
          + f"  ({report.seconds:.0f} s)")
    return 0
