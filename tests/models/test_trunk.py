"""Shared 2-D trunk: level shapes, parameter counts of the paper preset, gradients."""

from __future__ import annotations

import torch

from letvic.models.config import TrunkConfig, paper, tiny
from letvic.models.trunk import BEVTrunk


def n_params(m) -> int:
    return sum(p.numel() for p in m.parameters())


def test_tiny_shapes_and_gradients():
    cfg = tiny()
    trunk = BEVTrunk(cfg.trunk, cfg.vehicle_pillars.out_channels)
    h, w = cfg.vehicle_pillars.grid.shape
    x = torch.randn(2, cfg.vehicle_pillars.out_channels, h, w, requires_grad=True)
    outs = trunk(x)
    assert len(outs) == cfg.trunk.num_levels == 4
    expected = [(h // 2, w // 2), (h // 4, w // 4), (h // 8, w // 8), (h // 16, w // 16)]
    assert [tuple(o.shape) for o in outs] == [(2, cfg.trunk.fpn_channels, a, b) for a, b in expected]
    sum(o.square().mean() for o in outs).backward()
    assert x.grad.abs().sum() > 0
    assert all(p.grad is not None for p in trunk.parameters())


def test_odd_sizes_and_two_extra_levels():
    trunk = BEVTrunk(TrunkConfig(stage_channels=(8, 8, 8), stage_layers=(0, 0, 0), fpn_channels=8, extra_levels=2), 4)
    outs = trunk(torch.randn(1, 4, 25, 19))
    assert len(outs) == 5
    assert [tuple(o.shape[-2:]) for o in outs] == [(13, 10), (7, 5), (4, 3), (2, 2), (1, 1)]


def test_paper_parameter_counts():
    cfg = paper()
    trunk = BEVTrunk(cfg.trunk, cfg.vehicle_pillars.out_channels)
    assert round(n_params(trunk.backbone) / 1e6, 2) == 4.21
    assert round(n_params(trunk.neck) / 1e6, 2) == 2.48


def test_channels_last_on_cpu_same_values_as_nchw():
    """The trunk runs channels-last on CPU; its maps equal its modules run on the NCHW canvas."""
    torch.manual_seed(0)
    trunk = BEVTrunk(tiny().trunk, 16).eval()
    x = torch.randn(2, 16, 32, 32)
    with torch.no_grad():
        out = trunk(x)  # converted to channels-last inside forward
        reference = trunk.neck(trunk.backbone(x))  # the same modules on the NCHW layout
    assert all(o.is_contiguous(memory_format=torch.channels_last) for o in out)
    assert not reference[0].is_contiguous(memory_format=torch.channels_last)
    for a, b in zip(out, reference):
        torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
