"""Print what a LET-VIC checkpoint sends per infrastructure sweep: each FPN level's shape and bytes at float32 /
float16, then the serialised message (``len()``, header and payload) of each codec preset on real sweeps.

    python benchmarks/message_sizes.py src/letvic/assets/models/letvic_small.safetensors \
        --codec src/letvic/assets/models/letvic_small_codec.safetensors --data /work/data/sim_benchmark --sweeps 20

Presets with a learned bottleneck are measured on ``--codec`` (a checkpoint trained with that bottleneck; other
k are skipped); the others on the first checkpoint. Sizes with zstandard depend on the data: median over
``--sweeps`` val sweeps.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def main() -> None:
    from letvic.data.formats import open_dataset
    from letvic.engine.message_settings import MessageMeter, with_message
    from letvic.engine.trainer import load_model
    from letvic.models.codec_config import MESSAGE_PRESETS
    from letvic.runtime.split import roadside_features

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--codec", default=None, help="a codec checkpoint (its bottleneck presets are measured on it)")
    p.add_argument("--data", required=True)
    p.add_argument("--split", default="val")
    p.add_argument("--sweeps", type=int, default=20)
    args = p.parse_args()
    torch.set_num_threads(1)
    dataset = open_dataset(args.data, split=args.split)
    picks = np.linspace(0, len(dataset) - 1, num=min(args.sweeps, len(dataset))).round().astype(int)
    sweeps = [f.infrastructure for f in (dataset[int(i)] for i in picks) if f.infrastructure is not None]
    model = load_model(args.checkpoint).eval()
    levels = roadside_features(model, sweeps[0]).levels
    total = 0
    print("level | C x rows x cols | float32 B | float16 B")
    for i, lv in enumerate(levels):
        n = lv.numel()
        total += n
        print(f"{i} | {' x '.join(str(s) for s in lv.shape[1:])} | {4 * n} | {2 * n}")
    print(f"all | {total} values | {4 * total} | {2 * total}")
    print(f"\npreset | checkpoint | message bytes, median over {len(sweeps)} {args.split} sweeps (min - max)")
    for name, cfg in MESSAGE_PRESETS.items():
        path = args.codec if cfg.bottleneck_channels else args.checkpoint
        if path is None:
            continue
        try:
            m = with_message(load_model(path).eval(), name, [])
        except Exception as exc:  # a bottleneck the codec checkpoint was not trained with
            print(f"{name} | {path} | skipped ({str(exc).splitlines()[0][:80]}...)")
            continue
        meter = MessageMeter(m)
        for sweep in sweeps:
            meter.measure(sweep)
        s = meter.sizes
        print(f"{name} | {path.rsplit('/', 1)[-1]} | {np.median(s):.0f} ({min(s)} - {max(s)})")


if __name__ == "__main__":
    main()
