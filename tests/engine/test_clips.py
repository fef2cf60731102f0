from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch.utils.data

from letvic.engine.augment import AugmentConfig
from letvic.engine.clips import ClipConfig, ClipDataset, first_item
from letvic.errors import ConfigError

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def test_windows_cover_sequences():
    ds = ClipDataset(FIXTURE, None, ClipConfig(length=3, latency_frames=(0,), augment=AugmentConfig.off()))
    lengths = {s: len(v) for s, v in ds.readers[0].sequences().items()}
    assert len(ds) == sum(n - 2 for n in lengths.values())
    clip = ds[0]
    assert len(clip) == 3
    ts = [f.vehicle.timestamp for f in clip.frames]
    assert ts == sorted(ts) and len({f.sequence_id for f in clip.frames}) == 1


def test_deterministic_per_seed_epoch_index():
    cfg = ClipConfig(length=2, latency_frames=(0, 1, 2))
    a, b = ClipDataset(FIXTURE, None, cfg, seed=5), ClipDataset(FIXTURE, None, cfg, seed=5)
    for i in range(len(a)):
        np.testing.assert_array_equal(a[i].frames[0].vehicle.points, b[i].frames[0].vehicle.points)
        assert a[i].frames[-1].latency_frames == b[i].frames[-1].latency_frames
    drawn = set()
    for epoch in range(6):
        a.set_epoch(epoch)
        drawn |= {a[i].frames[0].latency_frames for i in range(len(a))}
    assert drawn == {0, 1, 2}


def test_loader_with_workers():
    ds = ClipDataset(FIXTURE, None, ClipConfig(length=2, latency_frames=(1,)))
    loader = torch.utils.data.DataLoader(ds, batch_size=1, num_workers=2, collate_fn=first_item)
    clips = list(loader)
    assert len(clips) == len(ds) and all(len(c) == 2 for c in clips)


def test_bad_config():
    with pytest.raises(ConfigError):
        ClipConfig(length=0)
    with pytest.raises(ConfigError):
        ClipConfig(latency_frames=())
    for p in (-0.1, 1.5):
        with pytest.raises(ConfigError, match="infrastructure_dropout"):
            ClipConfig(infrastructure_dropout=p)


def test_infrastructure_dropout():
    base = ClipConfig(length=2, latency_frames=(0,))
    kept = ClipDataset(FIXTURE, None, base, seed=3)
    full = [i for i in range(len(kept)) if all(f.infrastructure is not None for f in kept[i].frames)]
    assert len(full) >= 3  # the fixture has clips with every infrastructure frame present
    none = ClipDataset(FIXTURE, None, replace(base, infrastructure_dropout=1.0), seed=3)
    for i in full:
        for f, ref in zip(none[i].frames, kept[i].frames):
            assert f.infrastructure is None and f.T_veh_from_inf is None and f.latency_s == 0.0
            np.testing.assert_array_equal(f.vehicle.points, ref.vehicle.points)  # the same draws otherwise
            np.testing.assert_array_equal(f.gt.boxes.center, ref.gt.boxes.center)
    half = ClipDataset(FIXTURE, None, replace(base, infrastructure_dropout=0.5), seed=3)
    dropped = []
    for epoch in range(16):
        half.set_epoch(epoch)
        kept.set_epoch(epoch)
        for i in full:
            clip, ref = half[i], kept[i]
            gone = clip.frames[-1].infrastructure is None
            assert all((f.infrastructure is None) == gone for f in clip.frames)  # the whole clip or nothing
            if not gone:
                np.testing.assert_array_equal(clip.frames[-1].infrastructure.points,
                                              ref.frames[-1].infrastructure.points)
            dropped.append(gone)
    assert 0.25 < np.mean(dropped) < 0.75
