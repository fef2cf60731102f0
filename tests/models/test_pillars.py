"""Pillar encoder: voxelisation rules, decoration, canvas layout, empty clouds, limits, determinism."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from letvic.models.config import PillarConfig, tiny
from letvic.models.pillars import PillarEncoder


def cfg(**kw) -> PillarConfig:
    return replace(tiny().vehicle_pillars, **kw)


def cloud(n, gen, lo=-60.0, hi=60.0):
    xy = torch.rand(n, 2, generator=gen) * (hi - lo) + lo
    z = torch.rand(n, 1, generator=gen) * 10 - 6
    i = torch.rand(n, 1, generator=gen) * 255
    return torch.cat([xy, z, i], 1)


def test_shape_and_empty_clouds():
    gen = torch.Generator().manual_seed(0)
    enc = PillarEncoder(cfg())
    h, w = enc.grid.shape
    for training in (True, False):
        enc.train(training)
        out = enc([cloud(300, gen), torch.zeros(0, 4), cloud(1, gen, -1, 1)], generator=gen)
        assert out.shape == (3, 16, h, w)
        assert torch.isfinite(out).all()
        assert out[1].abs().sum() == 0
    enc.train()
    assert enc([torch.zeros(0, 4)]).shape == (1, 16, h, w)


def test_point_lands_in_row_y_col_x():
    c = cfg()
    enc = PillarEncoder(c).eval()
    g = c.grid
    x, y = 10.3, -20.7
    out = enc([torch.tensor([[x, y, 0.0, 5.0]])])
    nz = out[0].abs().sum(0).nonzero()
    row, col = int((y - g.y_min) // g.cell_y), int((x - g.x_min) // g.cell_x)
    assert nz.tolist() == [[row, col]]


def test_out_of_range_points_dropped():
    enc = PillarEncoder(cfg()).eval()
    pts = torch.tensor([[60.0, 0.0, 0.0, 1.0], [0.0, 0.0, 3.5, 1.0], [51.2, 0.0, 0.0, 1.0]])
    assert enc.voxelize([pts]).num_pillars == 0


def test_decoration_values():
    c = cfg()
    enc = PillarEncoder(c).eval()
    g = c.grid
    pts = torch.tensor([[0.1, 0.2, 1.0, 10.0], [0.5, 0.6, -1.0, 20.0]])
    p = enc.voxelize([pts])
    assert p.num_pillars == 1
    f = enc.decorate(p)
    assert f.shape == (2, 9)
    centre_x = g.x_min + (p.col[0].item() + 0.5) * g.cell_x
    centre_y = g.y_min + (p.row[0].item() + 0.5) * g.cell_y
    torch.testing.assert_close(f[:, :4], pts)
    torch.testing.assert_close(f[:, 4:7], pts[:, :3] - pts[:, :3].mean(0))
    torch.testing.assert_close(f[:, 7], pts[:, 0] - centre_x)
    torch.testing.assert_close(f[:, 8], pts[:, 1] - centre_y)
    legacy = PillarEncoder(replace(c, legacy_decoration=True)).eval()
    fl = legacy.decorate(legacy.voxelize([pts]))
    torch.testing.assert_close(fl[:, :2], f[:, 7:9])


def test_limits_train_and_test():
    gen = torch.Generator().manual_seed(1)
    c = cfg(max_points_per_pillar=3, max_pillars_train=5, max_pillars_test=7)
    enc = PillarEncoder(c)
    pts = cloud(2000, gen, -50, 50)
    enc.train()
    p = enc.voxelize([pts], generator=gen)
    assert p.num_pillars == 5
    assert torch.bincount(p.pillar_of_point).max() <= 3
    enc.eval()
    p = enc.voxelize([pts, pts])
    assert p.num_pillars == 14 and p.batch.tolist() == [0] * 7 + [1] * 7
    # evaluation keeps the most populated pillars
    full = PillarEncoder(cfg(max_points_per_pillar=10**6, max_pillars_test=10**6)).eval().voxelize([pts])
    counts = torch.bincount(full.pillar_of_point)
    kept = p.row[:7] * enc.grid.width + p.col[:7]
    all_cells = full.row * enc.grid.width + full.col
    kept_counts = counts[torch.isin(all_cells, kept)]
    assert kept_counts.min() >= counts.sort(descending=True).values[6]


def test_deterministic_given_generator():
    pts = cloud(3000, torch.Generator().manual_seed(2), -50, 50)
    c = cfg(max_points_per_pillar=2, max_pillars_train=50)
    torch.manual_seed(0)
    enc = PillarEncoder(c).train()
    a = enc([pts], generator=torch.Generator().manual_seed(7))
    b = enc([pts], generator=torch.Generator().manual_seed(7))
    d = enc([pts], generator=torch.Generator().manual_seed(8))
    torch.testing.assert_close(a, b)
    assert not torch.equal(a, d)


def test_max_over_real_points_only_and_gradients():
    enc = PillarEncoder(cfg()).eval()
    with torch.no_grad():
        enc.linear.weight.normal_()
    pts = torch.tensor([[0.1, 0.2, 1.0, 10.0], [0.5, 0.6, -1.0, 20.0], [30.0, 30.0, 0.0, 1.0]])
    out = enc([pts])
    p = enc.voxelize([pts])
    feats = torch.relu(enc.norm(enc.linear(enc.decorate(p))))
    first = feats[p.pillar_of_point == p.pillar_of_point[0]].max(0).values
    torch.testing.assert_close(out[0, :, p.row[0], p.col[0]], first)
    enc.train()
    enc([pts, pts]).sum().backward()
    assert enc.linear.weight.grad.abs().sum() > 0


def test_pillar_features_equal_linear_bn_relu_max_with_real_statistics():
    """The eval fold of BatchNorm into the Linear and the ReLU after the max give the textbook value."""
    gen = torch.Generator().manual_seed(3)
    enc = PillarEncoder(cfg())
    with torch.no_grad():
        enc.linear.weight.normal_(generator=gen)
        enc.norm.running_mean.normal_(generator=gen)
        enc.norm.running_var.uniform_(0.2, 3.0, generator=gen)
        enc.norm.weight.normal_(generator=gen)
        enc.norm.bias.normal_(generator=gen)
    pts = cloud(400, gen, -5, 5)
    for training in (False, True):
        enc.train(training)
        p = enc.voxelize([pts], generator=torch.Generator().manual_seed(0))
        with torch.no_grad():
            feats = torch.relu(enc.norm(enc.linear(enc.decorate(p))))
            expected = torch.stack([feats[p.pillar_of_point == i].max(0).values for i in range(p.num_pillars)])
            torch.testing.assert_close(enc.pillar_features(p), expected, atol=1e-5, rtol=1e-5)


def test_canvas_is_channels_last_on_cpu():
    gen = torch.Generator().manual_seed(4)
    enc = PillarEncoder(cfg()).eval()
    out = enc([cloud(200, gen)])
    assert out.is_contiguous(memory_format=torch.channels_last)
    assert out.reshape(out.shape[0], out.shape[1], -1).shape[-1] == out.shape[2] * out.shape[3]


def test_bad_points_shape():
    with pytest.raises(ValueError, match="points"):
        PillarEncoder(cfg())([torch.zeros(5, 3)])
