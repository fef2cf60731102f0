"""Simulate a cooperative LiDAR dataset (vehicle + roadside unit at an urban intersection) and write it as
V2X-Seq-SPD: point clouds, per-side and cooperative labels, calibrations with a planted calibration error,
and the split file. Prints a closing summary (objects and points per frame, the share of cooperative ground
truth seen only by the infrastructure or only by the vehicle).
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from letvic.arguments import number
    from letvic.sim.config import PRESETS

    parser.add_argument("out", help="output dataset root (created; an existing non-empty one needs --overwrite)")
    parser.add_argument("--preset", choices=PRESETS, default="demo",
                        help="demo: 3 x 6 s (quick); benchmark: 20 x 12 s (CPU training); sparse: 5 Hz, less overlap")
    parser.add_argument("--sequences", type=number(int, at_least=1), default=None, metavar="N", help="number of sequences")
    parser.add_argument("--extra-train-sequences", type=number(int, at_least=0), default=None, metavar="N",
                        help="N more sequences after the preset's, all in train; the preset's keep their files and "
                             "split (a larger training set scored on the same val / test scenes)")
    parser.add_argument("--seconds", type=number(float, above=0), default=None, metavar="T", help="length of each sequence (s)")
    parser.add_argument("--seed", type=number(int, at_least=0), default=None, metavar="S", help="master seed (default 0)")
    parser.add_argument("--frame-rate", type=number(float, above=0), default=None, metavar="HZ", help="sweep rate of both sensors")
    parser.add_argument("--calib-error-m", type=number(float, at_least=0), default=None, metavar="X",
                        help="scale of the per-sequence translation error of virtuallidar_to_world (m; 0 = none)")
    parser.add_argument("--calib-error-deg", type=number(float, at_least=0), default=None, metavar="Y",
                        help="largest per-sequence yaw error of virtuallidar_to_world (degrees; 0 = none)")
    parser.add_argument("--system-error-fraction", type=number(float, at_least=0, at_most=1), default=None, metavar="F",
                        help="share of the error that system_error_offset corrects (0-1)")
    parser.add_argument("--localization-noise-m", type=number(float, at_least=0), default=None, metavar="M",
                        help="per-frame noise of the written ego pose (m)")
    parser.add_argument("--phase-max-ms", type=number(float, at_least=0), default=None, metavar="MS",
                        help="largest infrastructure clock phase (ms, default 60)")
    parser.add_argument("--infra-drop-rate", type=number(float, at_least=0, at_most=1), default=None, metavar="P",
                        help="share of infrastructure sweeps lost in transmission (default 0)")
    parser.add_argument("--min-points", type=number(int, at_least=0), default=None, metavar="N", help="points needed for a label")
    parser.add_argument("--vehicle-beams", type=number(int, at_least=1), default=None, metavar="B", help="vehicle LiDAR beams")
    parser.add_argument("--infra-beams", type=number(int, at_least=1), default=None, metavar="B", help="infrastructure LiDAR beams")
    parser.add_argument("--pcd-encoding", choices=("binary", "binary_compressed", "ascii"), default="binary")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace an existing non-empty OUT whole (it is removed once the new dataset is complete)")


def config_from_args(args: argparse.Namespace):
    """The SimConfig of a parsed command line: the preset with the given flags overridden."""
    import dataclasses

    from letvic.sim.config import preset

    cfg = preset(args.preset)
    changes = {}
    for flag, name in (("sequences", "sequences"), ("extra_train_sequences", "extra_train_sequences"),
                       ("seconds", "seconds"), ("seed", "seed"),
                       ("frame_rate", "frame_rate_hz"), ("calib_error_m", "calib_error_m"),
                       ("calib_error_deg", "calib_error_deg"), ("system_error_fraction", "system_error_fraction"),
                       ("localization_noise_m", "localization_noise_m"), ("min_points", "min_points"),
                       ("infra_drop_rate", "infra_drop_rate")):
        value = getattr(args, flag)
        if value is not None:
            changes[name] = value
    if args.phase_max_ms is not None:
        changes["infra_phase_max_s"] = args.phase_max_ms / 1000.0
    if args.vehicle_beams is not None:
        changes["vehicle_lidar"] = dataclasses.replace(cfg.vehicle_lidar, beams=args.vehicle_beams)
    if args.infra_beams is not None:
        changes["infrastructure_lidar"] = dataclasses.replace(cfg.infrastructure_lidar, beams=args.infra_beams)
    return cfg.replace(**changes) if changes else cfg


def run(args: argparse.Namespace) -> int:
    import dataclasses
    from pathlib import Path

    from letvic.errors import ConfigError
    from letvic.outputs import output_dir, replace_dir
    from letvic.sim.simulate import simulate

    config = config_from_args(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"OUT {out}: is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and out.resolve() in (Path.cwd().resolve(), *Path.cwd().resolve().parents):
        raise ConfigError(f"OUT {out}: is the current folder or one above it; name a dataset folder")
    if out.is_dir() and any(out.iterdir()) and not args.overwrite:
        raise ConfigError(f"OUT {out}: exists and is not empty; pass --overwrite to replace it whole, or name a new folder")
    output_dir(out.absolute().parent, "OUT")
    # written into a temporary sibling and swapped in once complete: a failure leaves OUT as it was
    summary = replace_dir(out, lambda tmp: simulate(tmp, config, progress=not args.no_progress,
                                                    pcd_encoding=args.pcd_encoding))
    print(dataclasses.replace(summary, root=out).format())
    return 0
