"""Record a run in 3-D over time for Rerun (.rrd) or Foxglove (.mcap): both point clouds in the vehicle
LiDAR frame (one colour per side), the ground truth, the results file's boxes with track id, class and
score (a stable colour per track), each track's recent trajectory, the ego pose, and per frame the
infrastructure latency / message age and whether it ran vehicle-only (docs/visualisation.md).

Example:
  letvic record --data sim/demo --results demo_out/letvic_tracking.json --split val --out run.rrd
  letvic record --data sim/demo --results demo_out/letvic_tracking.json --frames 0:40 --out run.mcap
Needs the extra: pip install -e ".[viz3d]".
"""

from __future__ import annotations

import argparse


def frame_range(text: str) -> tuple[int | None, int | None]:
    """``A:B`` (either side may be empty) -> (A, B), positions in the split's frame order, B exclusive."""
    start, sep, stop = str(text).partition(":")
    try:
        if not sep:
            raise ValueError
        a = int(start) if start.strip() else None
        b = int(stop) if stop.strip() else None
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected A:B (frame positions, B exclusive, e.g. 0:50), got {text!r}") from None
    if (a is not None and a < 0) or (b is not None and b < 0) or (a is not None and b is not None and b <= a):
        raise argparse.ArgumentTypeError(f"expected 0 <= A < B, got {text!r}")
    return a, b


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--data", required=True, help="dataset root (V2X-Seq-SPD or V2X-Sim 2.0)")
    p.add_argument("--results", required=True, help="nuScenes-format results file (tracking or detection)")
    p.add_argument("--split", default="val", help="train, val, test or all (default val)")
    p.add_argument("--frames", type=frame_range, default=(None, None), metavar="A:B",
                   help="record only the split's frames A .. B-1 (dataset order; default all)")
    p.add_argument("--latency-frames", type=number(int, at_least=0), default=0,
                   help="infrastructure delay k in frames the run used (default 0)")
    p.add_argument("--latency-convention", default="letvic", choices=["letvic", "dair"])
    p.add_argument("--trail-seconds", type=number(float, at_least=0), default=3.0,
                   help="length of each track's trajectory (s, default 3)")
    p.add_argument("--out", required=True, help="the recording: FILE.rrd (Rerun) or FILE.mcap (Foxglove)")
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from letvic.data.formats import open_dataset
    from letvic.data.latency import LatencyConvention
    from letvic.errors import ConfigError, DataFormatError
    from letvic.eval.results import read_results
    from letvic.viz.record.recorder import check_recording_path, record_run

    out = check_recording_path(args.out, "--out", inputs=[args.results])
    split = None if args.split == "all" else args.split
    ds = open_dataset(args.data, split=split, latency_frames=args.latency_frames,
                      latency_convention=LatencyConvention.parse(args.latency_convention))
    if len(ds) == 0:
        raise ConfigError(f"--data {args.data}: split {args.split!r} has no frames; nothing to record")
    start, stop = args.frames
    if start is not None and start >= len(ds):
        raise ConfigError(f"--frames {start}:{'' if stop is None else stop}: split {args.split!r} has {len(ds)} "
                          f"frames (positions 0..{len(ds) - 1})")
    indices = list(range(len(ds)))[start:stop]
    results = read_results(args.results, known_tokens=ds.frame_ids)
    if not results.samples:
        raise DataFormatError(args.results, "holds no sample (its 'results' object is empty): nothing to record",
                              field="results")
    ids = ds.frame_ids
    if not any(ids[i] in results.samples for i in indices):
        raise ConfigError(f"--results {args.results}: none of the {len(indices)} frames to record has an entry "
                          "(check --split and --frames)")
    summary = record_run(ds, results.samples, out, indices, trail_seconds=args.trail_seconds,
                         progress=not args.no_progress)
    print(f"recorded {summary.frames} frames of {summary.sequences} sequence(s): {summary.predicted_boxes} "
          f"{results.kind.value} boxes, {summary.gt_boxes} ground-truth boxes; vehicle-only frames (no "
          f"infrastructure sweep): {summary.vehicle_only_frames}; frames without results: "
          f"{summary.frames_without_predictions}")
    print(f"wrote {summary.path}")
    return 0
