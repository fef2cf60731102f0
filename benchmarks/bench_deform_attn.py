"""Peak memory and time of one paper-size VIC cross-attention sampling call, each implementation.

Paper size (REFERENCE section 2): 200 x 200 = 40000 BEV queries, 8 heads of 32 channels, 4 FPN levels
of 256^2 / 128^2 / 64^2 / 32^2 cells, 4 height anchors x 2 points = 8 points per head and level
(BEVFormer's split of 8 points over 4 anchors, which the 4.94 M encoder parameter count implies),
two sides (vehicle and infrastructure, one call each).

Each implementation runs in its own subprocess; the peak resident memory above the inputs is read
from /proc/self/status (VmHWM after resetting it through /proc/self/clear_refs), so allocations that
tracemalloc cannot see are counted. On CUDA, torch.cuda.max_memory_allocated is used instead.

Implementations (letvic.ops.deform_attn): ``reference`` (stack then weight), ``grid`` (grid_sample level
by level over query chunks) and ``gather`` (one weighted embedding_bag per chunk; what ``ms_deform_attn``
runs on CPU without autograd).

    python benchmarks/bench_deform_attn.py [--queries 40000] [--chunk 10000] [--device cpu] [--train]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time


IMPLS = ("reference", "grid", "gather")


def _rss_kib(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"{key} not in /proc/self/status")


def _child(args: argparse.Namespace) -> None:
    import torch

    from letvic.ops.deform_attn import ms_deform_attn_gather, ms_deform_attn_grid, ms_deform_attn_reference

    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    fn = {"reference": ms_deform_attn_reference, "grid": ms_deform_attn_grid, "gather": ms_deform_attn_gather}[args.impl]
    side = args.side
    shapes = torch.tensor([[256, 256], [128, 128], [64, 64], [32, 32]], dtype=torch.long, device=device)
    s = int((shapes[:, 0] * shapes[:, 1]).sum())
    heads, dims, levels, points = 8, 32, 4, args.anchors * args.points_per_anchor
    gen = torch.Generator(device=device).manual_seed(0)
    value = torch.randn(1, s, heads, dims, generator=gen, device=device)
    loc = torch.rand(1, args.queries, heads, levels, points, 2, generator=gen, device=device)
    w = torch.rand(1, args.queries, heads, levels, points, generator=gen, device=device).softmax(-1)
    if args.train:
        for t in (value, loc, w):
            t.requires_grad_(True)
    cuda = device.type == "cuda"
    peaks, times = [], []
    for _ in range(side):  # one call per side
        if cuda:
            torch.cuda.synchronize()
            torch.cuda.reset_peak_memory_stats()
            base = torch.cuda.memory_allocated()
        else:
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")  # reset VmHWM to the current RSS
            base = _rss_kib("VmRSS") * 1024
        t0 = time.perf_counter()
        with torch.set_grad_enabled(args.train):
            out = fn(value, shapes, loc, w, query_chunk=args.chunk)
            if args.train:
                out.square().mean().backward()
        if cuda:
            torch.cuda.synchronize()
            peak = torch.cuda.max_memory_allocated() - base
        else:
            peak = _rss_kib("VmHWM") * 1024 - base
        times.append(time.perf_counter() - t0)
        peaks.append(peak)
        del out
    print(json.dumps({"impl": args.impl, "peak_bytes": max(peaks), "seconds_per_side": sum(times) / len(times)}))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--queries", type=int, default=40000)
    p.add_argument("--anchors", type=int, default=4)
    p.add_argument("--points-per-anchor", type=int, default=2)
    p.add_argument("--chunk", type=int, default=10000)
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--train", action="store_true", help="forward + backward instead of inference")
    p.add_argument("--side", type=int, default=2, help="calls (one per side)")
    p.add_argument("--impl", choices=list(IMPLS), help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.impl:
        _child(args)
        return 0
    results = {}
    for impl in IMPLS:
        cmd = [sys.executable, __file__, "--impl", impl] + sys.argv[1:]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            print(res.stderr, file=sys.stderr)
            return res.returncode
        results[impl] = json.loads(res.stdout.strip().splitlines()[-1])
    mode = "forward+backward" if args.train else "inference (no grad)"
    print(f"ms_deform_attn paper-size VIC cross-attention, {args.side} side(s), {mode}, device {args.device}")
    print(f"  Q={args.queries} heads=8x32 levels=256^2..32^2 points={args.anchors}x{args.points_per_anchor} "
          f"chunk={args.chunk}")
    for impl, r in results.items():
        print(f"  {impl:9s}: peak {r['peak_bytes'] / 2**30:7.3f} GiB   {r['seconds_per_side'] * 1000:9.1f} ms/side")
    for impl in ("grid", "gather"):
        ratio = results[impl]["peak_bytes"] / max(results["reference"]["peak_bytes"], 1)
        print(f"  {impl} / reference peak memory: {ratio:.3f} (target <= 0.25)")
    speed = results["grid"]["seconds_per_side"] / results["gather"]["seconds_per_side"]
    print(f"  gather is {speed:.2f}x as fast as grid")
    return 0


if __name__ == "__main__":
    sys.exit(main())
