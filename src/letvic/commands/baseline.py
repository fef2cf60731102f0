r"""Tracking by detection: a detector per frame, AB3DMOT across frames; writes the results files.

The detector is a PointPillars, FFNet or V2VNet checkpoint (``letvic train --model
pointpillars|ffnet|v2vnet``), or a LET-VIC /
LET-V checkpoint: then LET-VIC's own per-frame detections (the boxes of its detection results file)
are tracked by AB3DMOT instead of by its query life cycle ("LET-VIC detections + AB3DMOT", a
diagnostic that separates detection quality from association).

Example:
  letvic baseline --detector runs/pointpillars_early_small/final.safetensors --data sim/benchmark \
      --split val --latency-frames 2 --out results/pp_early_200ms.json
writes results/pp_early_200ms.json (tracking) and results/pp_early_200ms.detection.json (the
detector's boxes), the same files as ``letvic track``; score them with ``letvic evaluate``.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--detector", required=True,
                   help="detector weights (.safetensors): PointPillars, FFNet, V2VNet (letvic train --model "
                        "pointpillars|ffnet|v2vnet), or "
                        "LET-VIC / LET-V (letvic train): its own detections, tracked by AB3DMOT")
    p.add_argument("--data", required=True, help="SPD root")
    p.add_argument("--split", default="val", help="train, val, test or all (default val)")
    p.add_argument("--latency-frames", type=number(int, at_least=0), default=0, help="infrastructure delay k in frames (default 0)")
    p.add_argument("--latency-convention", default="letvic", choices=["letvic", "dair"])
    p.add_argument("--tracking-frame", default="vehicle", choices=["vehicle", "world"],
                   help="AB3DMOT's frame: the vehicle LiDAR frame as DAIR-V2X releases it (default), or the "
                        "world frame (ego motion removed)")
    p.add_argument("--min-score", type=number(float, at_least=0, at_most=1), default=None,
                   help="detections scoring below this are not tracked (default 0.1; the detection file keeps "
                        "them all)")
    p.add_argument("--out", required=True, help="tracking results JSON; the detection file goes beside it")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda, cuda:N")
    p.add_argument("--record", default=None, metavar="FILE",
                   help="also record the run in 3-D over time: FILE.rrd (Rerun) or FILE.mcap (Foxglove); needs "
                        'pip install -e ".[viz3d]" (docs/visualisation.md)')
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from letvic.baselines.ab3dmot.tracker import AB3DMOTConfig, TrackingFrame
    from letvic.baselines.pipeline import DEFAULT_TRACKING_MIN_SCORE, detect_and_track, load_frame_detector
    from letvic.baselines.fused_detector import FusedMapDetector
    from letvic.baselines.pointpillars.detector import PointPillars
    from letvic.commands.track import check_outputs, check_record, detection_path, write_result_pair
    from letvic.data.latency import LatencyConvention
    from letvic.data.formats import open_dataset
    from letvic.engine.distributed import pick_device
    from letvic.eval.results import results_from_predictions

    device = pick_device(args.device)
    out = check_outputs(args.out, inputs=[args.detector])
    record = check_record(args.record, [args.detector, out, detection_path(out)])
    detector = load_frame_detector(args.detector, device)
    split = None if args.split == "all" else args.split
    ds = open_dataset(args.data, split=split, latency_frames=args.latency_frames,
                      latency_convention=LatencyConvention.parse(args.latency_convention))
    if len(ds) == 0:
        from letvic.errors import ConfigError

        raise ConfigError(f"--data {args.data}: split {args.split!r} has no frames; nothing to track")
    frame = TrackingFrame.WORLD if args.tracking_frame == "world" else TrackingFrame.SENSOR
    min_score = DEFAULT_TRACKING_MIN_SCORE if args.min_score is None else args.min_score
    tracker = AB3DMOTConfig(tracking_frame=frame, min_score=min_score)
    run_ = detect_and_track(detector, ds, tracker, progress=not args.no_progress)
    tracking, detection = write_result_pair(out, results_from_predictions(run_.tracking, "tracking"),
                                            results_from_predictions(run_.detection, "detection"))
    if isinstance(detector, PointPillars):
        name = f"PointPillars ({detector.cfg.fusion.value} fusion)"
    elif isinstance(detector, FusedMapDetector):  # FFNet, V2VNet
        name = type(detector).__name__
    else:  # a LETVICDetector: the model's own detections
        name = ("LET-VIC" if detector.model.cfg.use_infrastructure else "LET-V") + " detections"
    print(f"{name} + AB3DMOT ({args.tracking_frame} frame): "
          f"{run_.frames} frames of {len(ds.sequences())} sequences at {run_.ms_per_frame:.0f} ms/frame on {device}; "
          f"vehicle-only frames (no infrastructure sweep, or a vehicle-only detector): {run_.vehicle_only_frames}; "
          f"frames capped at the protocol's box limit: {run_.capped_frames}")
    print(f"wrote {tracking} and {detection}")
    if record is not None:
        from letvic.viz.record.recorder import record_run

        summary = record_run(ds, {p.frame_id: p for p in run_.tracking}, record, vehicle_only=detector.vehicle_only,
                             progress=not args.no_progress)
        print(f"wrote {summary.path} ({summary.frames} frames)")
    return 0
