"""VIC cross-attention: height anchors, projection and normalisation per side, infrastructure mask, Eq. 2."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch

from letvic.errors import ConfigError
from letvic.geometry.bev_grid import BEVGrid
from letvic.models.attention_vic import (ProjectedSide, VICCrossAttention, height_anchor_points, inside_mask,
                                         project_anchors)
from letvic.models.config import tiny
from letvic.models.letvic import LETVIC

BEV = BEVGrid.from_range((-8.0, -8.0, -5.0, 8.0, 8.0, 3.0), 1.0)  # 16 x 16 queries
VEH = BEVGrid.from_range((-8.0, -8.0, -5.0, 8.0, 8.0, 3.0), 0.5)
INF = BEVGrid.from_range((0.0, -8.0, -5.0, 16.0, 8.0, 3.0), 0.5)
C, LEVELS = 8, 2


def transform(yaw=0.0, tx=0.0, ty=0.0, tz=0.0):
    T = torch.eye(4, dtype=torch.float64)
    T[0, 0], T[0, 1], T[1, 0], T[1, 1] = math.cos(yaw), -math.sin(yaw), math.sin(yaw), math.cos(yaw)
    T[:3, 3] = torch.tensor([tx, ty, tz], dtype=torch.float64)
    return T.unsqueeze(0)


def side(grid, T, gen, b=1, valid=None):
    h, w = grid.shape
    shapes = torch.tensor([[h, w], [h // 2, w // 2]])
    s = int((shapes[:, 0] * shapes[:, 1]).sum())
    value = torch.randn(b, s, C, generator=gen)
    anchors = height_anchor_points(BEV, 2)
    return ProjectedSide(value=value, spatial_shapes=shapes, ref_xy=project_anchors(anchors, T.expand(b, 4, 4)),
                         grid=grid, valid=torch.ones(b, dtype=torch.bool) if valid is None else valid)


def module(seed=0):
    torch.manual_seed(seed)
    vic = VICCrossAttention(C, 2, LEVELS, 4, 2).eval()
    with torch.no_grad():  # non-trivial offsets and weights
        vic.sampling_offsets.weight.normal_(std=0.3)
        vic.attention_weights.weight.normal_(std=0.3)
    return vic


def test_height_anchors_and_projection():
    a = height_anchor_points(BEV, 4)
    assert a.shape == (256, 4, 3)
    torch.testing.assert_close(a[0, :, 2], torch.tensor([-4.0, -2.0, 0.0, 2.0], dtype=torch.float64))
    assert a[0, 0, :2].tolist() == [-7.5, -7.5] and a[1, 0, :2].tolist() == [-6.5, -7.5]  # row-major, col = x
    T = transform(0.3, 5.0, -2.0, 1.0)
    xy = project_anchors(a, T)
    p = torch.cat([a[17, 3], torch.ones(1, dtype=torch.float64)])
    torch.testing.assert_close(xy[0, 17, 3], (T[0] @ p)[:2].float())


def test_normalisation_uses_each_sides_own_range():
    gen = torch.Generator().manual_seed(0)
    s = side(INF, transform(0.0, 10.0, 0.0), gen)  # vehicle x -> inf x + 10
    uv = s.normalise(None)
    x, y = -7.5 + 10.0, -7.5
    torch.testing.assert_close(uv[0, 0, 0], torch.tensor([(x - 0.0) / 16.0, (y + 8.0) / 16.0]))
    off = torch.tensor([0.8, -0.4]).expand(1, 256, 2)
    torch.testing.assert_close(s.normalise(off) - uv, torch.tensor([0.8 / 16, -0.4 / 16]).expand_as(uv))


def test_inside_mask():
    uv = torch.tensor([[[[0.5, 0.5], [1.2, 0.5]], [[1.1, 0.5], [-0.1, 0.5]], [[0.0, 0.5], [0.99, 1.0]]]])
    assert inside_mask(uv).tolist() == [[True, False, False]]


def test_shapes_and_eq2_normalisation():
    gen = torch.Generator().manual_seed(1)
    vic = module()
    veh = side(VEH, transform(), gen, b=2)
    inf = side(INF, transform(0.1, 4.0, 1.0), gen, b=2)  # half of the BEV is seen by the infrastructure
    q = torch.randn(2, 256, C, generator=gen)
    pos = torch.randn(1, 256, C, generator=gen)
    both = vic(q, pos, [veh, inf])
    assert both.shape == q.shape
    # per-side results: each side alone in the vehicle slot (mask 1 everywhere); invert output_proj + residual
    def raw(sides):
        out = vic(q, pos, sides) - q
        return torch.linalg.solve(vic.output_proj.weight, (out - vic.output_proj.bias).transpose(1, 2)).transpose(1, 2)
    r_veh, r_inf, r_both = raw([veh]), raw([inf]), raw([veh, inf])
    mask = inside_mask(inf.normalise(None)).unsqueeze(-1)
    assert 0.2 < mask.float().mean() < 0.8
    expected = torch.where(mask, (r_veh + r_inf) / 2, r_veh)
    torch.testing.assert_close(r_both, expected, atol=1e-4, rtol=1e-4)


def test_infrastructure_out_of_range_or_absent_equals_vehicle_only():
    gen = torch.Generator().manual_seed(2)
    vic = module()
    veh = side(VEH, transform(), gen, b=2)
    far = side(INF, transform(0.0, 500.0, 0.0), gen, b=2)
    near_absent = side(INF, transform(), gen, b=2, valid=torch.tensor([False, False]))
    q = torch.randn(2, 256, C, generator=gen)
    pos = torch.zeros(1, 256, C)
    alone = vic(q, pos, [veh])
    assert torch.equal(vic(q, pos, [veh, far]), alone)
    assert torch.equal(vic(q, pos, [veh, near_absent]), alone)
    # absent for one sample only: that sample equals vehicle-only, the other does not
    mixed = side(INF, transform(), gen, b=2, valid=torch.tensor([True, False]))
    out = vic(q, pos, [veh, mixed])
    torch.testing.assert_close(out[1], alone[1])
    assert not torch.allclose(out[0], alone[0])


def test_gradients_flow_to_both_sides():
    gen = torch.Generator().manual_seed(3)
    vic = module()
    vic.train()
    veh, inf = side(VEH, transform(), gen), side(INF, transform(), gen)
    veh.value.requires_grad_(True)
    inf.value.requires_grad_(True)
    q = torch.randn(1, 256, C, generator=gen, requires_grad=True)
    vic(q, torch.zeros(1, 256, C), [veh, inf]).square().mean().backward()
    assert veh.value.grad.abs().sum() > 0 and inf.value.grad.abs().sum() > 0 and q.grad.abs().sum() > 0
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in vic.parameters())


def test_sampling_locations_stay_float32_under_bf16():
    vic = module()
    uv = torch.full((1, 3, 2, 2), 0.123456789)
    off = torch.zeros(1, 3, 2, LEVELS, 4, 2, dtype=torch.bfloat16)
    loc = vic.sampling_locations(off, uv, torch.tensor([[256, 256], [128, 128]]))
    assert loc.dtype == torch.float32
    torch.testing.assert_close(loc, torch.full_like(loc, 0.123456789))


def _zero_started_gate(seed: int, prefix: str, **gate):
    """A gated cross-attention with a plain one's weights (its gate at its zero start), two sides, queries, and
    ``raw``: a call's output before its output projection. Asserts that the gate starts as the plain mean."""
    gen = torch.Generator().manual_seed(seed)
    plain = module()
    gated = VICCrossAttention(C, 2, LEVELS, 4, 2, **gate).eval()
    state = plain.state_dict()
    state |= {k: v for k, v in gated.state_dict().items() if k.startswith(prefix)}
    gated.load_state_dict(state)
    veh = side(VEH, transform(), gen, b=2)
    inf = side(INF, transform(0.1, 4.0, 1.0), gen, b=2)
    q = torch.randn(2, 256, C, generator=gen)
    pos = torch.randn(1, 256, C, generator=gen)
    torch.testing.assert_close(gated(q, pos, [veh, inf]), plain(q, pos, [veh, inf]), atol=1e-6, rtol=1e-6)
    torch.testing.assert_close(gated(q, pos, [veh]), plain(q, pos, [veh]), rtol=0, atol=0)

    def raw(sides):
        out = gated(q, pos, sides) - q
        w, b = gated.output_proj.weight, gated.output_proj.bias
        return torch.linalg.solve(w, (out - b).transpose(1, 2)).transpose(1, 2)

    seen = inside_mask(inf.normalise(None)).unsqueeze(-1)
    return gated, veh, inf, (q, pos), raw, seen, gen


def _one_side_per_head(raw, veh, inf, seen) -> None:
    """Head 0 takes the infrastructure where it sees, head 1 the vehicle."""
    r_veh, r_inf, r_both = raw([veh]), raw([inf]), raw([veh, inf])
    half = C // 2
    torch.testing.assert_close(r_both[..., half:], r_veh[..., half:], atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(r_both[..., :half], torch.where(seen, r_inf[..., :half], r_veh[..., :half]),
                               atol=1e-4, rtol=1e-4)


def test_side_gate_starts_as_the_mean_and_weighs_the_sides_per_head():
    gated, veh, inf, (q, pos), raw, seen, _ = _zero_started_gate(4, "side_gate.", side_gate_sides=2)
    # gate logits: head 0 all on the infrastructure, head 1 all on the vehicle (bias only; layout (side, head))
    with torch.no_grad():
        gated.side_gate.bias.copy_(torch.tensor([-50.0, 50.0, 50.0, -50.0]))
    _one_side_per_head(raw, veh, inf, seen)
    # and the gate learns from its zero start: it has a gradient where both sides are seen
    with torch.no_grad():
        gated.side_gate.bias.zero_()
    gated.train()
    gated(q, pos, [veh, inf]).square().mean().backward()
    assert gated.side_gate.weight.grad.abs().sum() > 0


def test_content_gate_starts_as_the_mean_and_follows_what_each_side_sampled():
    gated, veh, inf, (q, pos), raw, seen, gen = _zero_started_gate(5, "content_gate", content_gate_sides=2)
    r_veh, r_inf = raw([veh]), raw([inf])
    # a large per-side bias picks one side per head (layout (side, head))
    with torch.no_grad():
        gated.content_gate_bias.copy_(torch.tensor([[-50.0, 50.0], [50.0, -50.0]]))
    _one_side_per_head(raw, veh, inf, seen)
    # the logits read the samples: a weight on the sample's channels changes the mix where both sides are seen
    with torch.no_grad():
        gated.content_gate_bias.zero_()
        gated.content_gate.weight.normal_(generator=gen)
    moved = raw([veh, inf])
    both = seen.expand_as(moved)
    assert (moved - (r_veh + r_inf) / 2)[both].abs().max() > 1e-3
    torch.testing.assert_close(moved[~both], r_veh[~both], atol=1e-4, rtol=1e-4)
    with torch.no_grad():
        gated.content_gate.weight.zero_()
    gated.train()
    gated(q, pos, [veh, inf]).square().mean().backward()
    assert gated.content_gate.weight.grad.abs().sum() > 0 and gated.content_gate_bias.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="exclude"):
        VICCrossAttention(C, 2, LEVELS, 4, 2, side_gate_sides=2, content_gate_sides=2)


def test_side_scale_starts_as_the_mean_and_can_reach_the_sum():
    scaled, veh, inf, (q, pos), raw, seen, _ = _zero_started_gate(6, "side_scale", side_scale=True)
    r_veh, r_inf = raw([veh]), raw([inf])
    with torch.no_grad():
        scaled.side_scale.copy_(torch.stack([torch.zeros(C), torch.ones(C)]))  # b = 0, a = 1: the sum
    torch.testing.assert_close(raw([veh, inf]), r_veh + seen * r_inf, atol=1e-4, rtol=1e-4)
    with torch.no_grad():
        scaled.side_scale.copy_(torch.stack([torch.ones(C), torch.ones(C)]))  # b = a = 1: the roadside where seen
    torch.testing.assert_close(raw([veh, inf]), torch.where(seen, r_inf, r_veh), atol=1e-4, rtol=1e-4)
    with torch.no_grad():
        scaled.side_scale.fill_(0.5)
    scaled.train()
    scaled(q, pos, [veh, inf]).square().mean().backward()
    assert scaled.side_scale.grad[0].abs().sum() > 0 and scaled.side_scale.grad[1].abs().sum() > 0
    with pytest.raises(ValueError, match="exclude"):
        VICCrossAttention(C, 2, LEVELS, 4, 2, content_gate_sides=2, side_scale=True)


def test_the_model_config_refuses_both_gates_and_builds_the_one_asked_for():
    base = tiny()
    with pytest.raises(ConfigError, match="side_gate, content_gate exclude each other: set one$"):
        replace(base, encoder=replace(base.encoder, side_gate=True, content_gate=True))
    with pytest.raises(ConfigError, match="side_gate, side_scale exclude each other: set one$"):
        replace(base, encoder=replace(base.encoder, side_gate=True, side_scale=True))
    with pytest.raises(ConfigError, match="content_gate, side_scale exclude each other"):
        replace(base, encoder=replace(base.encoder, content_gate=True, side_scale=True))
    model = LETVIC(replace(base, encoder=replace(base.encoder, content_gate=True)))
    attns = [layer.cross_attn for layer in model.encoder.layers]
    assert attns and all(a.content_gate is not None and a.side_gate is None for a in attns)
