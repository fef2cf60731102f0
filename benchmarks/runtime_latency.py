#!/usr/bin/env python
"""The cooperative runtime's figures on this machine: latency, throughput, and AMOTA against offline tracking.

For each ``--speed``: runs ``letvic cooperate`` (the roadside and the vehicle as two processes over zenoh on
loopback, 1 torch thread each by default) on ``--data``'s split and reads its runtime.json: per-frame
end-to-end latency p50 / p95 / p99 (vehicle sweep due -> its tracks, queueing behind earlier frames
included), message age and transport time, messages and bytes per second, fused / vehicle-only frames.
It then picks the offline latency ``k`` (frames) whose median pair latency is nearest the runtime's
median message age, runs ``letvic track --latency-frames k`` on the same split, scores both results with
``letvic evaluate`` and reports both AMOTAs. Prints a markdown table (``--json``: one JSON object) and writes
OUT/runtime_latency.json.

Usage: python benchmarks/runtime_latency.py --data ROOT [--checkpoint CKPT] [--split val] [--speed 1]
       [--speed 0.25] [--threads 1] [--out DIR] [--json]
A small root: ``letvic simulate ROOT --preset demo`` (3 sequences x 6 s; its val split is 60 frames).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from letvic.data.formats import open_dataset
from letvic.runtime.launch import shipped_checkpoint

#: offline latencies tried when matching the runtime's measured age (frames)
MAX_LATENCY_FRAMES = 6


def letvic(*argv: str) -> str:
    """Run one ``letvic`` subcommand; its standard output (raises on failure, showing its error output)."""
    proc = subprocess.run([sys.executable, "-m", "letvic", *argv], capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"letvic {argv[0]} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return proc.stdout


def amota(data: str, split: str, results: Path, out: Path) -> float:
    letvic("evaluate", "--data", data, "--split", split, "--results", str(results), "--out", str(out), "--json")
    return float(json.loads((out / "metrics.json").read_text())["AMOTA"])


def offline_latencies_ms(data: str, split: str) -> dict[int, float]:
    """Median pair latency (ms) of the split at each delay k in frames (the LET-VIC convention)."""
    out = {}
    for k in range(MAX_LATENCY_FRAMES + 1):
        ds = open_dataset(data, split=split, latency_frames=k)
        frames = [ds.get(i, load_points=False) for i in range(len(ds))]
        values = [f.latency_s for f in frames if f.infrastructure is not None] or [0.0]
        out[k] = 1000.0 * statistics.median(values)
    return out


def measure(data: str, checkpoint: str, split: str, speed: float, threads: int, out: Path) -> dict:
    run_dir = out / f"runtime_speed{speed:g}"
    letvic("cooperate", "--data", data, "--out", str(run_dir), "--checkpoint", checkpoint, "--split", split,
           "--speed", repr(speed), "--threads", str(threads))
    figures = json.loads((run_dir / "runtime.json").read_text())
    figures.pop("per_frame", None)
    figures["amota_runtime"] = amota(data, split, run_dir / "tracking.json", run_dir / "eval")
    return figures


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True)
    p.add_argument("--checkpoint", default=str(shipped_checkpoint()))
    p.add_argument("--split", default="val")
    p.add_argument("--speed", type=float, action="append", default=None, help="replay speed (repeatable; default 1)")
    p.add_argument("--threads", type=int, default=1, help="torch threads per process (default 1)")
    p.add_argument("--out", default="runtime_latency_out")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    latencies = offline_latencies_ms(args.data, args.split)
    runs = [measure(args.data, args.checkpoint, args.split, s, args.threads, out) for s in (args.speed or [1.0])]
    offline: dict[int, float] = {}
    for run in runs:
        age = run["age_ms"]["p50"]
        k = min(latencies, key=lambda j: abs(latencies[j] - age)) if age is not None else 0
        if k not in offline:
            results = out / f"offline_k{k}.json"
            letvic("track", "--checkpoint", args.checkpoint, "--data", args.data, "--split", args.split,
                   "--latency-frames", str(k), "--out", str(results), "--no-progress")
            offline[k] = amota(args.data, args.split, results, out / f"eval_offline_k{k}")
        run.update(offline_latency_frames=k, offline_latency_ms=latencies[k], amota_offline=offline[k])
    summary = dict(data=args.data, checkpoint=args.checkpoint, split=args.split, threads=args.threads, runs=runs,
                   offline_latency_ms=latencies)
    (out / "runtime_latency.json").write_text(json.dumps(summary, indent=1) + "\n")
    if args.json:
        print(json.dumps(summary))
        return 0

    def num(value, scale: float = 1.0) -> str:
        return "-" if value is None else f"{value * scale:.2f}"

    def q(block: dict) -> str:
        return " / ".join("-" if block[k] is None else f"{block[k]:.0f}" for k in ("p50", "p95", "p99"))

    print("| speed | frames (fused / vehicle-only) | end-to-end ms p50 / p95 / p99 | message age ms p50 / p95 / p99 | "
          "transport ms p50 / p95 / p99 | vehicle step ms p50 | msg/s | MB/s | refused | AMOTA runtime | "
          "AMOTA offline (k, ms) |")
    print("|---" * 11 + "|")
    for run in runs:
        refused = sum(run["rejected"].values())
        print(f"| {run['speed']:g} | {run['frames']} ({run['fused_frames']} / {run['vehicle_only_frames']}) | "
              f"{q(run['end_to_end_ms'])} | {q(run['age_ms'])} | {q(run['transport_ms'])} | "
              f"{run['step_ms']['p50']:.0f} | {num(run['messages_per_s'])} | {num(run['bytes_per_s'], 1e-6)} | "
              f"{refused} | {run['amota_runtime']:.3f} | {run['amota_offline']:.3f} "
              f"(k={run['offline_latency_frames']}, {run['offline_latency_ms']:.0f} ms) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
