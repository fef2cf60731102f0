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
