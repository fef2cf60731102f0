"""Demo: run the roadside unit and the vehicle as two processes on this machine, over zenoh on loopback, and
print the figures (frames, message age, end-to-end latency, messages and bytes per second, refusals).

Example:
  letvic simulate sim/demo --preset demo
  letvic cooperate --data sim/demo --out coop/ --evaluate
makes a key pair in coop/keys/, starts `letvic vehicle` (listening on 127.0.0.1 on a free port) and
`letvic roadside` (connecting to it), starts both replays at the same instant, waits for both, and leaves
coop/tracking.json, coop/tracking.detection.json and coop/runtime.json. The fault flags are passed to the
roadside (a lossy, late, reordering or duplicating link).
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--data", required=True, metavar="ROOT", help="V2X-Seq-SPD (or V2X-Sim) root to replay")
    p.add_argument("--out", default="cooperate", metavar="DIR", help="results, figures and keys (default ./cooperate)")
    p.add_argument("--checkpoint", default=None, help="LET-VIC weights (default: the shipped letvic_small)")
    p.add_argument("--split", default="val", help="train, val, test or all (default val)")
    p.add_argument("--speed", type=number(float, above=0), default=1.0, help="replay speed (default 1: real time)")
    p.add_argument("--dtype", choices=("float16", "float32"), default="float16", help="features sent (float16)")
    p.add_argument("--max-age-ms", type=number(float, at_least=0), default=None,
                   help="the vehicle fuses no older message (default: the vehicle's)")
    p.add_argument("--threads", type=number(int, at_least=1), default=None, metavar="N",
                   help="torch threads per process (default: half the CPUs each)")
    p.add_argument("--device", default="cpu", help="device of both processes (default cpu)")
    p.add_argument("--evaluate", action="store_true", help="score the tracking results (letvic evaluate) at the end")
    p.add_argument("--timeout-s", type=number(float, above=0), default=None,
                   help="stop both if they run longer than this (default: the replay's length + 5 minutes)")
    faults = p.add_argument_group("fault injection on the roadside's link")
    faults.add_argument("--drop", type=number(float, at_least=0, at_most=1), default=0.0, help="loss probability")
    faults.add_argument("--delay-ms", type=number(float, at_least=0), default=0.0, help="added delay")
    faults.add_argument("--reorder", type=number(float, at_least=0, at_most=1), default=0.0, help="reorder probability")
    faults.add_argument("--duplicate", type=number(float, at_least=0, at_most=1), default=0.0,
                        help="duplicate probability")


def run(args: argparse.Namespace) -> int:
    import json
    import os

    from letvic.commands.vehicle import FIGURES_FILE, TRACKING_FILE
    from letvic.errors import ConfigError
    from letvic.outputs import output_dir
    from letvic.runtime.keys import write_key_pair
    from letvic.runtime.launch import free_loopback_port, run_pair, shipped_checkpoint
    from letvic.runtime.replay import open_replay

    checkpoint = args.checkpoint or str(shipped_checkpoint())
    if not os.path.isfile(checkpoint):
        raise ConfigError(f"--checkpoint {checkpoint}: no such file")
    _, schedule = open_replay(args.data, args.split)  # a bad root or split fails here, before any process
    out = output_dir(args.out, "--out")
    private, public = write_key_pair(output_dir(out / "keys", "--out"), overwrite=True)
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    threads = args.threads or max(1, (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                                      else os.cpu_count() or 2) // 2)
    common = ["--checkpoint", checkpoint, "--data", str(args.data), "--split", args.split, "--speed", str(args.speed),
              "--start-at", "stdin", "--threads", str(threads), "--device", args.device]
    vehicle = ["vehicle", *common, "--listen", endpoint, "--trust", str(public), "--out", str(out)]
    if args.max_age_ms is not None:
        vehicle += ["--max-age-ms", str(args.max_age_ms)]
    roadside = ["roadside", *common, "--connect", endpoint, "--key", str(private), "--dtype", args.dtype,
                "--drop", str(args.drop), "--delay-ms", str(args.delay_ms), "--reorder", str(args.reorder),
                "--duplicate", str(args.duplicate)]
    timeout = args.timeout_s or schedule.duration_s / args.speed + 300.0
    print(f"cooperate: {len(schedule.vehicle)} vehicle and {len(schedule.infrastructure)} infrastructure sweeps, "
          f"{schedule.duration_s / args.speed:.1f} s at speed {args.speed:g}; zenoh on {endpoint}; {threads} "
          f"torch thread(s) per process", flush=True)
    run_pair(vehicle, roadside, timeout)
    figures = json.loads((out / FIGURES_FILE).read_text())
    print(format_figures(figures))
    if args.evaluate:
        from letvic.cli import main

        main(["evaluate", "--data", str(args.data), "--split", args.split, "--results", str(out / TRACKING_FILE)])
    return 0


def format_figures(figures: dict) -> str:
    """The figures of a runtime.json as a few lines."""
    def ms(block: dict) -> str:
        return " / ".join("-" if block.get(q) is None else f"{block[q]:.0f}" for q in ("p50", "p95", "p99"))

    rejected = ", ".join(f"{k} {v}" for k, v in figures["rejected"].items() if v) or "none"
    rate = "-" if figures["messages_per_s"] is None else f"{figures['messages_per_s']:.1f}"
    mb = "-" if figures["bytes_per_s"] is None else f"{figures['bytes_per_s'] / 1e6:.2f}"
    return "\n".join([
        f"frames tracked         {figures['frames']} of {figures['expected_frames']} (fused {figures['fused_frames']}, "
        f"vehicle-only {figures['vehicle_only_frames']})",
        f"message age  p50/95/99 {ms(figures['age_ms'])} ms (vehicle capture - roadside capture; the model's offset)",
        f"end-to-end   p50/95/99 {ms(figures['end_to_end_ms'])} ms (vehicle sweep due -> its tracks)",
        f"transport    p50/95/99 {ms(figures['transport_ms'])} ms (roadside signed -> vehicle received)",
        f"vehicle step p50/95/99 {ms(figures['step_ms'])} ms",
        f"messages     {figures['accepted']} accepted of {figures['received']} received, {rate} msg/s, {mb} MB/s; "
        f"refused: {rejected}",
    ])
