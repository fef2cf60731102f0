"""Temporal self-attention: shapes, ego-motion alignment of the previous BEV, no-prev path, gradients."""

from __future__ import annotations

import math

import torch

from letvic.geometry.bev_grid import BEVGrid
from letvic.models.attention_tsa import TemporalSelfAttention, aligned_reference_points, bev_reference_points
from letvic.ops.deform_attn import ms_deform_attn

GRID = BEVGrid.from_range((-16.0, -16.0, -5.0, 16.0, 16.0, 3.0), 1.0)  # 32 x 32


def motion(yaw, tx, ty):
    T = torch.eye(4, dtype=torch.float64)
    T[0, 0], T[0, 1], T[1, 0], T[1, 1] = math.cos(yaw), -math.sin(yaw), math.sin(yaw), math.cos(yaw)
    T[0, 3], T[1, 3] = tx, ty
    return T


def linear_field(xy):
    """A feature field linear in metric position (bilinear sampling reproduces it exactly)."""
    return torch.stack([0.3 * xy[..., 0] - 0.2 * xy[..., 1] + 1.0, 0.1 * xy[..., 1], -0.05 * xy[..., 0]], -1)


def cell_centres():
    c = torch.from_numpy(GRID.cell_centres()).float()  # (H, W, 2)
    return c.reshape(-1, 2)


def test_reference_points_are_cell_centres():
    ref = bev_reference_points(GRID)
    xy = cell_centres()
    torch.testing.assert_close(ref[:, 0] * GRID.size_x + GRID.x_min, xy[:, 0])
    torch.testing.assert_close(ref[:, 1] * GRID.size_y + GRID.y_min, xy[:, 1])
    torch.testing.assert_close(aligned_reference_points(GRID, torch.eye(4).unsqueeze(0))[0], ref)


def test_rotated_shifted_previous_bev_lines_up():
    T = motion(0.35, 2.3, -1.7).unsqueeze(0)  # current -> previous
    xy_curr = cell_centres()
    prev_bev = linear_field(cell_centres()).unsqueeze(0)  # features on the previous grid, (1, Q, 3)
    ref = aligned_reference_points(GRID, T)  # (1, Q, 2)
    loc = ref.view(1, -1, 1, 1, 1, 2)
    ones = torch.ones(1, loc.shape[1], 1, 1, 1)
    sampled = ms_deform_attn(prev_bev.unsqueeze(2), torch.tensor([list(GRID.shape)]), loc, ones)
    # The same world point, expressed in the previous frame:
    pts = torch.cat([xy_curr.double(), torch.zeros(len(xy_curr), 1, dtype=torch.float64),
                     torch.ones(len(xy_curr), 1, dtype=torch.float64)], 1)
    xy_prev = (T[0] @ pts.T).T[:, :2].float()
    expected = linear_field(xy_prev)
    h, w = GRID.shape
    inner = ((ref[0] > 1.0 / w) & (ref[0] < 1 - 1.0 / w)).all(-1)  # away from the zero-padded border
    assert inner.float().mean() > 0.5
    torch.testing.assert_close(sampled[0][inner], expected[inner], atol=1e-4, rtol=1e-4)


def identity_tsa(c=3):
    tsa = TemporalSelfAttention(c, 1, 1).eval()
    with torch.no_grad():
        for lin in (tsa.value_proj, tsa.output_proj):
            lin.weight.copy_(torch.eye(c))
            lin.bias.zero_()
        tsa.sampling_offsets.bias.zero_()
    return tsa


def test_module_aligns_previous_entry_only():
    """out - query = mean(prev sampled at the ego-moved points, query sampled at its own cell)."""
    tsa = identity_tsa()
    T = motion(-0.2, -3.0, 1.0).unsqueeze(0)
    xy = cell_centres()
    prev_bev = linear_field(xy).unsqueeze(0)
    query = linear_field(xy + 5.0).unsqueeze(0)
    ref_curr = bev_reference_points(GRID)
    ref_prev = aligned_reference_points(GRID, T)
    out = tsa(query, torch.zeros_like(query), GRID.shape, ref_curr, prev_bev, ref_prev)
    shapes = torch.tensor([list(GRID.shape)])
    ones = torch.ones(1, len(xy), 1, 1, 1)
    prev_s = ms_deform_attn(prev_bev.unsqueeze(2), shapes, ref_prev.view(1, -1, 1, 1, 1, 2), ones)
    torch.testing.assert_close(out, query + 0.5 * (prev_s + query), atol=1e-5, rtol=1e-5)
    # a bug that also shifts the current entry would not give that
    wrong = ms_deform_attn(query.unsqueeze(2), shapes, ref_prev.view(1, -1, 1, 1, 1, 2), ones)
    assert (wrong - query).abs().max() > 0.1


def test_no_previous_bev_uses_current_twice_and_shapes():
    torch.manual_seed(0)
    tsa = TemporalSelfAttention(8, 2, 2).eval()
    q = torch.randn(2, GRID.height * GRID.width, 8)
    pos = torch.randn(1, q.shape[1], 8)
    ref = bev_reference_points(GRID)
    a = tsa(q, pos, GRID.shape, ref)
    b = tsa(q, pos, GRID.shape, ref, prev_bev=q)
    moved = aligned_reference_points(GRID, motion(0.3, 4, 0).expand(2, 4, 4))
    c = tsa(q, pos, GRID.shape, ref, prev_bev=q, ref_prev=moved)
    assert a.shape == q.shape
    torch.testing.assert_close(a, b)
    assert not torch.allclose(a, c)


def test_gradients_flow():
    torch.manual_seed(1)
    tsa = TemporalSelfAttention(8, 2, 2, query_chunk=100)
    q = torch.randn(1, GRID.height * GRID.width, 8, requires_grad=True)
    prev = torch.randn(1, q.shape[1], 8, requires_grad=True)
    out = tsa(q, torch.zeros_like(q), GRID.shape, bev_reference_points(GRID), prev,
              aligned_reference_points(GRID, motion(0.1, 1, 1).unsqueeze(0)))
    out.square().mean().backward()
    assert q.grad.abs().sum() > 0 and prev.grad.abs().sum() > 0
    for name, p in tsa.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name
