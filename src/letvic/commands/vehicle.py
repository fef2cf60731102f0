"""The vehicle: replay the vehicle sweeps of a root at their times, subscribe to the roadside messages, and
track every frame with LET-VIC's vehicle half, fusing the newest accepted message with its measured age as
the time offset (vehicle-only when none is fresh). Writes the tracking and detection results files that
`letvic evaluate` scores, and runtime.json (the figures); prints a live status line.

Example:
  letvic vehicle --checkpoint M --data ROOT --trust keys/roadside.pub --out results/
  letvic evaluate --data ROOT --results results/tracking.json
Only messages signed by a --trust key, sent within --window-ms of this machine's clock, not seen before and
within --max-message-bytes are used; every refusal is counted by reason (forged, replayed, stale,
malformed, oversized, incompatible).
"""

from __future__ import annotations

import argparse

#: names of the files written into --out
TRACKING_FILE = "tracking.json"
FIGURES_FILE = "runtime.json"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number
    from letvic.runtime.guard import DEFAULT_MAX_BYTES, DEFAULT_WINDOW_S
    from letvic.runtime.options import add_common_arguments
    from letvic.runtime.vehicle import DEFAULT_MAX_AGE_S

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    add_common_arguments(p, listens_by_default=True)
    p.add_argument("--trust", action="append", required=True, metavar="PUBLIC",
                   help="a roadside unit's public key (letvic keys); repeatable")
    p.add_argument("--out", required=True, metavar="DIR",
                   help=f"folder for {TRACKING_FILE}, its .detection.json twin and {FIGURES_FILE}")
    p.add_argument("--max-age-ms", type=number(float, at_least=0), default=1000 * DEFAULT_MAX_AGE_S,
                   help="fuse no message older than this at use (default %(default)g)")
    p.add_argument("--window-ms", type=number(float, above=0), default=1000 * DEFAULT_WINDOW_S,
                   help="refuse messages signed further than this from this machine's clock (default %(default)g)")
    p.add_argument("--max-message-bytes", type=number(int, at_least=1), default=DEFAULT_MAX_BYTES,
                   help="size bound of a message (default %(default)d)")
    p.add_argument("--status-every", type=number(int, at_least=1), default=10, metavar="N",
                   help="print the status line every N frames when not on a terminal (default 10)")
    p.add_argument("--record", default=None, metavar="FILE",
                   help="after the run, record it in 3-D over time: FILE.rrd (Rerun) or FILE.mcap (Foxglove), "
                        "with each frame's message age; needs pip install -e \".[viz3d]\" (docs/visualisation.md)")


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    from pathlib import Path

    from letvic.commands.track import check_outputs, check_record, write_result_pair
    from letvic.engine.distributed import pick_device
    from letvic.engine.trainer import load_model
    from letvic.eval.results import results_from_predictions
    from letvic.outputs import output_dir, write_together
    from letvic.runtime.guard import GuardConfig, MessageGuard
    from letvic.runtime.keys import load_trusted_key
    from letvic.runtime.message import model_id
    from letvic.runtime.options import check_start_at, endpoints, set_threads, start_time
    from letvic.runtime.replay import ReplayClock, open_replay
    from letvic.runtime.split import roadside_shapes
    from letvic.runtime.tracker import VehicleTracker
    from letvic.runtime.transport import Inbox, Subscriber, open_session
    from letvic.runtime.vehicle import VehicleLoop

    check_start_at(args.start_at)
    out = output_dir(args.out, "--out")
    tracking_path = check_outputs(out / TRACKING_FILE, inputs=[args.checkpoint, *args.trust])
    record = check_record(args.record, [args.checkpoint, *args.trust, tracking_path])
    set_threads(args.threads)
    trusted = [load_trusted_key(path) for path in args.trust]
    model = load_model(args.checkpoint, pick_device(args.device))
    dataset, schedule = open_replay(args.data, args.split)
    guard = MessageGuard(trusted, model_id(model), roadside_shapes(model),
                         GuardConfig(max_bytes=args.max_message_bytes, window_s=args.window_ms / 1000.0),
                         None if model.message is None else model.message.codec_id())
    inbox = Inbox(args.max_message_bytes)
    tty = sys.stderr.isatty()

    def status(report):
        if tty:
            print(f"\rvehicle: {report.status_line()}", end="", file=sys.stderr, flush=True)
        elif report.frames % args.status_every == 0 or report.frames == report.expected_frames:
            print(f"vehicle: {report.status_line()}", file=sys.stderr, flush=True)

    session = open_session(endpoints(args, listens_by_default=True))
    try:
        subscriber = Subscriber(session, inbox, args.topic)
        clock = ReplayClock(start_time(args.start_at), args.speed)
        loop = VehicleLoop(VehicleTracker(model), dataset, schedule, guard, inbox, clock, args.max_age_ms / 1000.0,
                           on_frame=status)
        report = loop.run()
        subscriber.close()
    finally:
        session.close()
    if tty:
        print(file=sys.stderr)
    tracking, detection = write_result_pair(tracking_path, results_from_predictions(loop.tracking, "tracking"),
                                            results_from_predictions(loop.detection, "detection"))
    figures = dict(report.summary(), speed=args.speed, split=args.split, data=str(args.data),
                   checkpoint=str(args.checkpoint), device=str(model.device),
                   per_frame=dict(age_ms=report.age_ms, end_to_end_ms=report.end_to_end_ms,
                                  transport_ms=report.transport_ms, step_ms=report.step_ms))
    [figures_path] = write_together([(Path(out) / FIGURES_FILE, lambda tmp: tmp.write_text(
        json.dumps(_no_nan(figures), indent=1, allow_nan=False) + "\n"))])
    print(f"vehicle: {report.status_line()}")
    print(f"vehicle: wrote {tracking}, {detection} and {figures_path}", flush=True)
    if record is not None:
        print(f"vehicle: wrote {record_loop(loop, record)}", flush=True)
    return 0


def record_loop(loop, path):
    """Record a finished vehicle loop's frames (vehicle sweeps, GT, tracks, message ages) to ``path``."""
    from letvic.data.structures import CooperativeFrame
    from letvic.viz.record.recorder import Recorder

    with Recorder(path) as recorder:
        for sweep, tracking, age in zip(loop.schedule.vehicle, loop.tracking, loop.ages_s):
            frame = CooperativeFrame(loop.dataset.vehicle_frame(sweep.frame_id), None, None, 0.0,
                                     loop.dataset.ground_truth(sweep.index))
            recorder.add_frame(frame, tracking, message_age_s=age, vehicle_only=age is None)
    return path


def _no_nan(value):
    """``value`` with NaN floats (a percentile of no values) as None, for strict JSON."""
    import math

    if isinstance(value, dict):
        return {k: _no_nan(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_no_nan(v) for v in value]
    return None if isinstance(value, float) and math.isnan(value) else value
