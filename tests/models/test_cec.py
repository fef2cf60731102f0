"""Calibration error compensation: zero-init equals NONE, exact metric shifts, a planted error is recovered."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from letvic.geometry.bev_grid import BEVGrid
from letvic.models.attention_vic import ProjectedSide, height_anchor_points, project_anchors
from letvic.models.bev_encoder import BEVEncoder, SideFeatures
from letvic.models.cec import CalibrationCompensation, sample_level
from letvic.models.config import CECMode, tiny

BEV = BEVGrid.from_range((-8.0, -8.0, -5.0, 8.0, 8.0, 3.0), 1.0)
INF = BEVGrid.from_range((0.0, -8.0, -5.0, 16.0, 8.0, 3.0), 0.25)


def inf_side(T_x=6.0):
    T = torch.eye(4, dtype=torch.float64).unsqueeze(0)
    T[0, 0, 3] = T_x
    ref = project_anchors(height_anchor_points(BEV, 2), T)
    shapes = torch.tensor([list(INF.shape)])
    return ProjectedSide(value=torch.zeros(1, INF.height * INF.width, 3), spatial_shapes=shapes, ref_xy=ref, grid=INF,
                         valid=torch.ones(1, dtype=torch.bool))


@pytest.mark.parametrize("mode", list(CECMode))
def test_offsets_shape_and_zero_init(mode):
    cec = CalibrationCompensation(mode, 2, 256, 8)
    q = torch.randn(2, 256, 8)
    off = cec(q, [torch.randn(2, 256, 8)])
    if mode is CECMode.NONE:
        assert off is None
    else:
        assert off.shape == (2, 256, 2, 2) and torch.equal(off, torch.zeros_like(off))


def test_global_offset_shifts_sampling_by_exact_metres():
    cec = CalibrationCompensation(CECMode.GLOBAL, 2, 256, 8)
    dx, dy = 0.7, -1.1
    with torch.no_grad():
        cec.offset[1] = torch.tensor([dx, dy])
    s = inf_side()
    off = cec(torch.zeros(1, 256, 8))
    assert torch.equal(off[:, :, 0], torch.zeros(1, 256, 2))  # the vehicle side is untouched
    shift = s.normalise(off[:, :, 1]) - s.normalise(None)
    torch.testing.assert_close(shift, torch.tensor([dx / INF.size_x, dy / INF.size_y]).expand_as(shift))


def test_per_query_offset_moves_only_its_cell():
    cec = CalibrationCompensation(CECMode.PER_QUERY, 2, 256, 8)
    with torch.no_grad():
        cec.offset[37, 1] = torch.tensor([0.5, 0.25])
    off = cec(torch.zeros(1, 256, 8))
    s = inf_side()
    shift = s.normalise(off[:, :, 1]) - s.normalise(None)
    torch.testing.assert_close(shift[0, 37], torch.tensor([0.5 / 16, 0.25 / 16]).expand(2, 2))
    assert shift[0, torch.arange(256) != 37].abs().max() == 0
    with pytest.raises(ValueError, match="per-query"):
        cec(torch.zeros(1, 100, 8))


def test_predicted_head_planted_bias_and_needs_features():
    cec = CalibrationCompensation(CECMode.PREDICTED, 2, 256, 8)
    assert cec.needs_features
    with torch.no_grad():
        cec.head[-1].bias.copy_(torch.tensor([0.0, 0.0, 0.3, -0.2]))
    off = cec(torch.randn(1, 256, 8), [torch.randn(1, 256, 8)])  # infrastructure absent -> zero-filled
    torch.testing.assert_close(off[0, :, 1], torch.tensor([0.3, -0.2]).expand(256, 2))
    with pytest.raises(ValueError, match="sampled"):
        cec(torch.randn(1, 256, 8))


def field(x, y):
    return torch.stack([torch.sin(0.4 * x) + 0.1 * y, torch.cos(0.3 * y) - 0.05 * x, 0.02 * x * y], dim=-1)


def test_planted_calibration_error_is_recovered_by_global_cec():
    """The infrastructure map is drawn with a (dx, dy) error; learning the GLOBAL offset recovers it."""
    planted = torch.tensor([0.6, -0.45])
    centres = torch.from_numpy(INF.cell_centres()).float()  # (H, W, 2) where the map claims each cell is
    # What the infrastructure sees at a claimed position p is the world at p - planted:
    level = field(centres[..., 0] - planted[0], centres[..., 1] - planted[1]).permute(2, 0, 1).unsqueeze(0)
    s = inf_side(T_x=8.0)
    target_xy = s.ref_xy.mean(2)  # true (well-calibrated) positions of the queries, (1, Q, 2)
    target = field(target_xy[..., 0], target_xy[..., 1])
    uv0 = s.normalise(None).mean(2)
    keep = ((uv0 > 0.1) & (uv0 < 0.9)).all(-1).unsqueeze(-1)  # away from the zero-padded border
    cec = CalibrationCompensation(CECMode.GLOBAL, 2, 256, 3)
    opt = torch.optim.Adam(cec.parameters(), lr=0.05)
    for _ in range(150):
        uv = s.normalise(cec(torch.zeros(1, 256, 3))[:, :, 1]).mean(2)
        loss = ((sample_level(level, uv) - target) * keep).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    torch.testing.assert_close(cec.offset[1].detach(), planted, atol=0.02, rtol=0)


@pytest.mark.parametrize("mode", [CECMode.GLOBAL, CECMode.PER_QUERY, CECMode.PREDICTED])
def test_encoder_with_zero_init_cec_equals_none(mode):
    cfg = tiny()
    torch.manual_seed(0)
    base = BEVEncoder(replace(cfg.encoder, cec=CECMode.NONE), cfg.trunk.num_levels).eval()
    other = BEVEncoder(replace(cfg.encoder, cec=mode), cfg.trunk.num_levels).eval()
    missing, unexpected = other.load_state_dict(base.state_dict(), strict=False)
    assert not unexpected and all(k.startswith("cec.") for k in missing)
    gen = torch.Generator().manual_seed(1)
    c = cfg.encoder.embed_dims
    levels = lambda: [torch.randn(1, c, 32 // 2 ** i, 32 // 2 ** i, generator=gen) for i in range(4)]
    T_inf = torch.eye(4).unsqueeze(0)
    T_inf[0, 0, 3] = 30.0
    sides = [SideFeatures(levels(), cfg.vehicle_pillars.grid, torch.eye(4).unsqueeze(0), torch.zeros(1)),
             SideFeatures(levels(), cfg.infrastructure_pillars.grid, T_inf, torch.tensor([0.1]))]
    with torch.no_grad():
        torch.testing.assert_close(other(sides), base(sides))
        if mode is CECMode.GLOBAL:  # and a non-zero offset changes the result
            other.cec.offset.fill_(2.0)
            assert not torch.allclose(other(sides), base(sides))


def test_bad_mode():
    with pytest.raises(ValueError, match="CECMode"):
        CalibrationCompensation("global", 2, 4, 8)  # type: ignore[arg-type]


def test_predicted_head_learns_from_zero_init():
    """The zero-initialised output layer still receives a gradient through the sampling locations."""
    cfg = tiny()
    torch.manual_seed(3)
    enc = BEVEncoder(replace(cfg.encoder, cec=CECMode.PREDICTED), cfg.trunk.num_levels)
    gen = torch.Generator().manual_seed(4)
    c = cfg.encoder.embed_dims
    levels = [torch.randn(1, c, 32 // 2 ** i, 32 // 2 ** i, generator=gen) for i in range(4)]
    T_inf = torch.eye(4).unsqueeze(0)
    T_inf[0, 0, 3] = 30.0
    sides = [SideFeatures(levels, cfg.vehicle_pillars.grid, torch.eye(4).unsqueeze(0), torch.zeros(1)),
             SideFeatures([x.flip(-1) for x in levels], cfg.infrastructure_pillars.grid, T_inf, torch.tensor([0.1]))]
    enc(sides).square().mean().backward()
    grad = enc.cec.head[-1].weight.grad
    assert grad is not None and grad.abs().sum() > 0
