"""Cooperative BEV encoder end to end on the tiny preset: shapes, LET-V path, out-of-range and empty
infrastructure, temporal input, gradients, bf16 autocast, paper-preset parameter counts."""

from __future__ import annotations

import math

import pytest
import torch

from letvic.models.bev_encoder import BEVEncoder, SideFeatures
from letvic.models.config import paper, tiny
from letvic.models.pillars import PillarEncoder
from letvic.models.trunk import BEVTrunk

CFG = tiny()


def n_params(m) -> int:
    return sum(p.numel() for p in m.parameters())


def T(yaw=0.0, tx=0.0, ty=0.0, b=1):
    m = torch.eye(4, dtype=torch.float64)
    m[0, 0], m[0, 1], m[1, 0], m[1, 1] = math.cos(yaw), -math.sin(yaw), math.sin(yaw), math.cos(yaw)
    m[0, 3], m[1, 3] = tx, ty
    return m.unsqueeze(0).repeat(b, 1, 1)


@pytest.fixture(scope="module")
def parts():
    torch.manual_seed(0)
    veh = PillarEncoder(CFG.vehicle_pillars).eval()
    inf = PillarEncoder(CFG.infrastructure_pillars).eval()
    trunk = BEVTrunk(CFG.trunk, CFG.vehicle_pillars.out_channels).eval()
    enc = BEVEncoder(CFG.encoder, CFG.trunk.num_levels).eval()
    return veh, inf, trunk, enc


def clouds(b, gen, n=400):
    return [torch.cat([torch.rand(n, 2, generator=gen) * 100 - 50, torch.rand(n, 1, generator=gen) * 4 - 3,
                       torch.rand(n, 1, generator=gen) * 255], 1) for _ in range(b)]


def make_sides(parts, b=2, gen=None, inf_T=None, inf_points=None):
    veh, inf, trunk, _ = parts
    gen = gen or torch.Generator().manual_seed(1)
    v = SideFeatures(trunk(veh(clouds(b, gen))), CFG.vehicle_pillars.grid, T(b=b), torch.zeros(b))
    pts = inf_points if inf_points is not None else [c + torch.tensor([50.0, 0, 0, 0]) for c in clouds(b, gen)]
    i = SideFeatures(trunk(inf(pts)), CFG.infrastructure_pillars.grid,
                     inf_T if inf_T is not None else T(0.2, 45.0, 3.0, b=b), torch.full((b,), 0.1))
    return v, i


def test_shapes_vehicle_only_and_cooperative(parts):
    enc = parts[3]
    h, w = CFG.encoder.bev_shape
    v, i = make_sides(parts)
    with torch.no_grad():
        coop = enc([v, i])
        alone = enc([v])
        temporal = enc([v, i], prev_bev=coop, T_prev_from_curr=T(0.05, 1.0, 0.0, b=2))
    for out in (coop, alone, temporal):
        assert out.shape == (2, h * w, CFG.encoder.embed_dims) and torch.isfinite(out).all()
    assert not torch.allclose(coop, alone) and not torch.allclose(coop, temporal)


def test_infrastructure_out_of_range_equals_vehicle_only(parts):
    enc = parts[3]
    v, i = make_sides(parts, inf_T=T(0.0, 1000.0, 0.0, b=2))
    with torch.no_grad():
        assert torch.equal(enc([v, i]), enc([v]))


def test_empty_point_clouds(parts):
    enc = parts[3]
    empty = [torch.zeros(0, 4), torch.zeros(0, 4)]
    veh, inf, trunk, _ = parts
    v = SideFeatures(trunk(veh(empty)), CFG.vehicle_pillars.grid, T(b=2), torch.zeros(2))
    _, i = make_sides(parts, inf_points=empty)
    with torch.no_grad():
        out = enc([v, i])
    assert torch.isfinite(out).all()


def test_previous_bev_alignment_changes_with_motion(parts):
    enc = parts[3]
    v, i = make_sides(parts)
    with torch.no_grad():
        prev = enc([v, i])
        still = enc([v, i], prev_bev=prev, T_prev_from_curr=T(b=2))
        still_none = enc([v, i], prev_bev=prev)
        moved = enc([v, i], prev_bev=prev, T_prev_from_curr=T(0.3, 5.0, 0.0, b=2))
    torch.testing.assert_close(still, still_none)
    assert not torch.allclose(still, moved)


def test_gradients_reach_every_parameter():
    torch.manual_seed(2)
    veh, inf = PillarEncoder(CFG.vehicle_pillars), PillarEncoder(CFG.infrastructure_pillars)
    trunk = BEVTrunk(CFG.trunk, CFG.vehicle_pillars.out_channels)
    enc = BEVEncoder(CFG.encoder, CFG.trunk.num_levels)
    with torch.no_grad():
        enc.cec.offset.fill_(0.3)  # zero-init CEC has zero gradient only where the field is flat
    modules = (veh, inf, trunk, enc)
    v, i = make_sides(modules, b=1)
    prev = torch.randn(1, enc.bev_queries.shape[0], CFG.encoder.embed_dims)
    enc([v, i], prev_bev=prev, T_prev_from_curr=T(0.1, 2.0, 0.0)).square().mean().backward()
    for m in modules:
        for name, p in m.named_parameters():
            assert p.grad is not None and torch.isfinite(p.grad).all(), name
    assert enc.cec.offset.grad.abs().sum() > 0 and enc.bev_queries.grad.abs().sum() > 0


def test_bf16_autocast(parts):
    enc = parts[3]
    v, i = make_sides(parts)
    with torch.no_grad():
        ref = enc([v, i])
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out = enc([v, i])
    assert torch.isfinite(out.float()).all()
    assert (out.float() - ref).abs().mean() < 0.1


def test_bad_inputs(parts):
    enc = parts[3]
    v, i = make_sides(parts)
    with pytest.raises(ValueError, match="levels"):
        enc([SideFeatures(v.levels[:2], v.grid, v.T_side_from_veh, v.time_offset_s)])
    with pytest.raises(ValueError, match="sides"):
        enc([v, i, i])
    with pytest.raises(ValueError, match="prev_bev"):
        enc([v], prev_bev=torch.zeros(1, 3, 3))


def test_paper_parameter_counts():
    cfg = paper()
    enc = BEVEncoder(cfg.encoder, cfg.trunk.num_levels)
    assert round(n_params(enc.layers) / 1e6, 2) == 4.94
    assert enc.bev_queries.numel() == 10_240_000
