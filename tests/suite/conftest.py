"""Tiny suite configurations: cut-down simulator presets and 1-step tiny-preset training."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from letvic.sim.config import SimConfig, preset

#: every training run of a test suite: one optimiser step on 2-frame clips, no validation
FAST_TRAIN = ("clips.length=2", "num_workers=0", "val_split=", "max_iters=1")


def tiny_sim(name: str, seconds: float) -> SimConfig:
    """The named simulator preset cut down to 3 short sequences (train / val / test 1 / 1 / 1), coarse sensors."""
    base = preset(name)
    return base.replace(
        sequences=3, seconds=seconds, warmup_s=12.0, split_fractions=(0.34, 0.33, 0.33),
        vehicle_lidar=dataclasses.replace(base.vehicle_lidar, beams=16, azimuth_res_deg=0.5),
        infrastructure_lidar=dataclasses.replace(base.infrastructure_lidar, beams=24, azimuth_res_deg=0.3),
    )


def tiny_suite_kwargs(out: Path) -> dict:
    """SuiteConfig keywords for a whole suite on tiny data with 1-step tiny models (checkpoints in out/assets)."""
    return dict(out=out, latencies_ms=(0, 100), train=True, preset="tiny", train_overrides=FAST_TRAIN,
                benchmark_sim=tiny_sim("benchmark", 0.5), sparse_sim=tiny_sim("sparse", 1.0), visual_frames=2,
                cost_frames=2, assets=out / "assets", progress=False)
