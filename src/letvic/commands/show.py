"""Draw a bird's-eye view of one cooperative frame: both point clouds in the vehicle LiDAR frame (one colour
per side), the cooperative ground-truth boxes with headings and the infrastructure field of view.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    parser.add_argument("root", help="dataset root: V2X-Seq-SPD or V2X-Sim 2.0 (detected)")
    parser.add_argument("--frame", required=True, metavar="ID",
                        help="vehicle frame id (SPD: e.g. 000009; V2X-Sim: the sample token)")
    parser.add_argument("--out", default=None, metavar="PNG", help="output image (default bev_<ID>.png)")
    parser.add_argument("--latency-frames", type=number(int, at_least=0), default=0, metavar="K",
                        help="use the infrastructure frame K frames late (default 0)")
    parser.add_argument("--extent", type=number(float, above=0), default=60.0, metavar="M", help="half width of the view (metres)")


def run(args: argparse.Namespace) -> int:
    from letvic.data.formats import open_dataset
    from letvic.errors import ConfigError
    from letvic.viz.bev import plot_frame

    dataset = open_dataset(args.root, latency_frames=args.latency_frames)
    ids = dataset.frame_ids
    frame_id = str(args.frame).zfill(6) if str(args.frame).isdigit() else str(args.frame)
    if frame_id not in ids:
        shown = ", ".join(ids[:5]) + (" ..." if len(ids) > 5 else "")
        raise ConfigError(f"--frame {args.frame}: not a cooperative vehicle frame of {args.root} (ids: {shown})")
    if args.extent <= 0:
        raise ConfigError(f"--extent must be > 0, got {args.extent}")
    from letvic.outputs import output_file

    out = output_file(args.out or f"bev_{frame_id}.png", "--out")
    frame = dataset[ids.index(frame_id)]
    out = plot_frame(frame, out, extent_m=args.extent)
    print(f"wrote {out}")
    return 0
