"""Track an SPD split with a trained checkpoint; writes nuScenes-format tracking and detection results.

Example:
  letvic track --checkpoint models/letvic_small.safetensors --data sim/benchmark --split val \
      --latency-frames 2 --out results/letvic_200ms.json
writes results/letvic_200ms.json (tracking) and results/letvic_200ms.detection.json, together (each
to a temporary first, renamed once both are written).
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--checkpoint", required=True, help="weights file written by letvic train (.safetensors)")
    p.add_argument("--data", required=True, help="SPD root")
    p.add_argument("--split", default="val", help="train, val, test or all (default val)")
    p.add_argument("--latency-frames", type=number(int, at_least=0), default=0, help="infrastructure delay k in frames (default 0)")
    p.add_argument("--latency-convention", default="letvic", choices=["letvic", "dair"])
    p.add_argument("--out", required=True, help="tracking results JSON; the detection file goes beside it")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="tracking.KEY=VALUE",
                   help="override an inference setting of the checkpoint's TrackingConfig, e.g. "
                        "tracking.birth_score=0.3 or tracking.duplicate_radius=0.5, or of its message codec, e.g. "
                        "message.quantisation=int8 or message.sparsity_threshold=0.5 (repeatable)")
    p.add_argument("--message", default=None, metavar="PRESET",
                   help="run with this message codec preset (none, float16, int8, k4, k8, k16, k8_sparse30, "
                        "k8_sparse50; a bottleneck k* needs a checkpoint trained with it; docs/model.md)")
    p.add_argument("--message-bytes", action="store_true",
                   help="also measure the serialised message of every infrastructure sweep used (bytes per frame: "
                        "median and range printed, per-frame sizes written to OUT.message.json)")
    p.add_argument("--no-infrastructure", action="store_true",
                   help="drop every infrastructure sweep: vehicle-only inference, as with the V2X link down")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda, cuda:N")
    p.add_argument("--record", default=None, metavar="FILE",
                   help="also record the run in 3-D over time: FILE.rrd (Rerun) or FILE.mcap (Foxglove); needs "
                        'pip install -e ".[viz3d]" (docs/visualisation.md)')
    p.add_argument("--no-progress", action="store_true")


def detection_path(tracking_path):
    """Where the detection twin of a tracking results file goes: NAME.detection.json."""
    from pathlib import Path

    p = Path(tracking_path)
    return p.with_name(p.stem + ".detection" + (p.suffix or ".json"))


def write_result_pair(out, tracking, detection):
    """Write the tracking results file ``out`` and its detection twin together (temporaries renamed last:
    a failure leaves neither new file). Returns the two paths."""
    from letvic.eval.results import write_results
    from letvic.outputs import write_together

    return write_together([(out, lambda tmp: write_results(tmp, tracking)),
                           (detection_path(out), lambda tmp: write_results(tmp, detection))])


def check_outputs(out, inputs=()):
    """``--out`` and its detection twin checked before any work (not a folder, not under a file, not an input)."""
    from letvic.outputs import output_file

    out = output_file(out, "--out", inputs)
    output_file(detection_path(out), "--out (its .detection.json twin)", inputs)
    return out


def check_record(path, inputs=()):
    """``--record FILE`` checked before any work (suffix, its library, a writable place); None when not given."""
    if path is None:
        return None
    from letvic.viz.record.recorder import check_recording_path

    return check_recording_path(path, "--record", inputs)


def run(args: argparse.Namespace) -> int:
    from letvic.data.latency import LatencyConvention
    from letvic.data.formats import open_dataset
    from letvic.engine.distributed import pick_device
    from letvic.engine.inference import track_dataset
    from letvic.engine.inference import with_tracking_overrides
    from letvic.engine.trainer import load_model
    from letvic.eval.results import results_from_predictions

    device = pick_device(args.device)
    out = check_outputs(args.out, inputs=[args.checkpoint])
    record = check_record(args.record, [args.checkpoint, out, detection_path(out)])
    from letvic.engine.message_settings import MessageMeter, is_message_key, with_message

    model = load_model(args.checkpoint, device)
    model = with_message(model, args.message, [o for o in args.overrides if is_message_key(o)])
    model = with_tracking_overrides(model, [o for o in args.overrides if not is_message_key(o)])
    split = None if args.split == "all" else args.split
    ds = open_dataset(args.data, split=split, latency_frames=args.latency_frames,
                      latency_convention=LatencyConvention.parse(args.latency_convention))
    if len(ds) == 0:
        from letvic.errors import ConfigError

        raise ConfigError(f"--data {args.data}: split {args.split!r} has no frames; nothing to track")
    if args.no_infrastructure:
        from letvic.data.vehicle_only import VehicleOnly

        ds = VehicleOnly(ds)
    meter = MessageMeter(model) if args.message_bytes else None
    run_ = track_dataset(model, ds, progress=not args.no_progress, meter=meter)
    tracking, detection = write_result_pair(out, results_from_predictions(run_.tracking, "tracking"),
                                            results_from_predictions(run_.detection, "detection"))
    print(f"tracked {run_.frames} frames of {len(ds.sequences())} sequences at {run_.ms_per_frame:.0f} ms/frame on "
          f"{device}; vehicle-only frames (no infrastructure sweep, or a LET-V model): {run_.vehicle_only_frames}; "
          f"frames capped at the protocol's box limit: {run_.capped_frames}")
    print(f"wrote {tracking} and {detection}")
    if meter is not None:
        import json

        import numpy as np

        from letvic.models.codec_config import describe

        sizes = meter.sizes
        summary = {"codec": describe(model.cfg.message), "frames": len(sizes),
                   "median_bytes": float(np.median(sizes)) if sizes else None,
                   "min_bytes": min(sizes, default=None), "max_bytes": max(sizes, default=None), "bytes": sizes}
        path = out.with_name(out.stem + ".message.json")
        path.write_text(json.dumps(summary))
        print(f"message bytes per frame over {len(sizes)} infrastructure sweeps: median {summary['median_bytes']}, "
              f"min {summary['min_bytes']}, max {summary['max_bytes']} (len of the signed message); wrote {path}")
    if record is not None:
        from letvic.viz.record.recorder import record_run

        uses_infrastructure = model.cfg.use_infrastructure
        summary = record_run(ds, {p.frame_id: p for p in run_.tracking}, record,
                             vehicle_only=lambda f: f.infrastructure is None or not uses_infrastructure,
                             progress=not args.no_progress)
        print(f"wrote {summary.path} ({summary.frames} frames)")
    return 0

