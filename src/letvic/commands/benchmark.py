"""Reproduce the paper's experiments on one machine: Table I (every model at 0-300 ms latency),
Table III (LET-VIC per CEC mode, with and without calibration error), Table II (LET-V vs LET-VIC on
the sparse preset), a cost table and a visual comparison. Writes results.json, results.md, plots
and visual/ into --out. Stages are cached: a re-run only redoes what changed. A model whose
checkpoint is missing gets "not available (run with --train)" rows; --train trains it (resumably)
under --budget-min minutes. See docs/benchmark.md.

Example:
  letvic benchmark                                   # simulate the benchmark preset, all suites
  letvic benchmark --suite latency --train --budget-min 60 --out bench
  letvic benchmark --data /data/V2X-Seq-SPD --suite latency --latencies 0,100,200,300
  letvic benchmark --sparse-data /data/V2X-Sim-2.0 --suite sparse --latencies 0,200,400
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--data", default=None, help="SPD root for the latency / CEC suites (default: simulate)")
    p.add_argument("--clean-data", default=None,
                   help="the --data scenes without calibration error (CEC upper bound; simulated without --data)")
    p.add_argument("--sparse-data", default=None,
                   help="root for the sparse suite (Table II): V2X-Sim 2.0 (the paper's) or SPD, detected "
                        "(default: simulate 'sparse')")
    p.add_argument("--suite", default="all", help="latency, cec, sparse, a comma list, or all (default)")
    p.add_argument("--out", default="benchmark_out", help="output folder (default benchmark_out)")
    p.add_argument("--train", action="store_true", help="train missing checkpoints (resumable)")
    p.add_argument("--budget-min", type=number(float, at_least=0), default=60.0, help="training budget per model, minutes (default 60; 0: no limit, the full schedule)")
    p.add_argument("--latencies", default="0,100,200,300", help="latencies in ms (default 0,100,200,300)")
    p.add_argument("--split", default="val", help="split to evaluate (default val)")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda")
    p.add_argument("--threads", type=number(int, at_least=0), default=0, help="torch threads (0: torch's default)")
    p.add_argument("--models", default="", help="comma list of model names (letvic_small, ...) to restrict to")
    p.add_argument("--preset", default="small", help="model preset of the suite's checkpoints (default small)")
    p.add_argument("--assets", default=None,
                   help="folder of the shipped checkpoints (default: the package's assets/models)")
    p.add_argument("--visual-frames", type=number(int, at_least=0), default=8, help="frames in the visual comparison (0: none)")
    p.add_argument("--bandwidth", action="store_true",
                   help="also the bandwidth table: the message codec settings at 0 and 300 ms on the main data "
                        "(OUT/bandwidth.md, OUT/plots/bandwidth.png, results.json's 'bandwidth'; docs/benchmark.md)")
    p.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from letvic.suite.config import ASSETS, Suite, SuiteConfig, parse_latencies
    from letvic.outputs import output_dir
    from letvic.suite.runner import run_benchmark

    output_dir(args.out, "--out")  # before any work: not a file, not under one
    def path(v):
        return Path(v) if v else None

    cfg = SuiteConfig(data=path(args.data), out=Path(args.out), suites=Suite.parse_list(args.suite),
                      latencies_ms=parse_latencies(args.latencies), split=args.split, train=args.train,
                      budget_min=args.budget_min, device=args.device, threads=args.threads,
                      models=tuple(m.strip() for m in args.models.split(",") if m.strip()),
                      clean_data=path(args.clean_data), sparse_data=path(args.sparse_data), preset=args.preset,
                      visual_frames=args.visual_frames, assets=path(args.assets) or ASSETS,
                      progress=not args.no_progress)
    report = run_benchmark(cfg)
    ran = len(report.log.ran_stages())
    ok = sum(r.ok for r in report.rows)
    print(f"\n{ok}/{len(report.rows)} rows with metrics; {ran} stages ran, "
          f"{len(report.log.records) - ran} cached ({report.seconds:.0f} s)")
    print(f"wrote {report.results_md}, {report.results_json}, {len(report.plots)} plots, "
          f"{len(report.visual)} visual frames" + (f", {report.gif}" if report.gif else ""))
    if args.bandwidth:
        from letvic.engine.distributed import pick_device
        from letvic.suite.bandwidth import bandwidth_markdown, run_bandwidth, write_bandwidth

        root = cfg.data or cfg.out / "data" / "benchmark"
        records = run_bandwidth(root, cfg.split, cfg.assets, cfg.out, pick_device(cfg.device), report.log,
                                report.rows, report.costs, progress=cfg.progress)
        md, png = write_bandwidth(records, cfg.out)
        print("\n" + bandwidth_markdown(records) + f"wrote {md}" + (f", {png}" if png else ""))
    return 0
