"""Temporal Self-Attention (BEVFormer): BEV queries attend to a queue [previous BEV, current queries].

The previous BEV lives on the previous frame's BEV grid. Instead of rotating the previous BEV image
and shifting reference points (the released approach, whose shift also - wrongly - moved the
current entry), each current BEV cell centre ``p`` (metres, current vehicle LiDAR frame, z = 0) is
mapped exactly through the ego motion, ``p_prev = T_prev_from_curr @ p``, and normalised on the
grid: that is the reference point of the PREVIOUS-BEV entry only. The current entry keeps the
plain cell centres. With no previous BEV the current queries fill both entries (plain centres).

Per head, sampling offsets (pixels of the BEV grid, divided by (W, H)) and attention weights are
predicted from ``[previous BEV, query + pos]`` (2C wide); weights are a softmax over the points of
each queue entry; the two entries' results are averaged, projected, and added to the query.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from letvic.geometry.bev_grid import BEVGrid
from letvic.ops.deform_attn import ms_deform_attn
from letvic.ops.dropout import Dropout

QUEUE = 2  # [previous BEV, current queries]


def bev_reference_points(grid: BEVGrid, device: torch.device | None = None) -> Tensor:
    """(H * W, 2) normalised (x, y) of the BEV cell centres, row-major (rows = y, cols = x)."""
    h, w = grid.shape
    ys = (torch.arange(h, dtype=torch.float32, device=device) + 0.5) / h
    xs = (torch.arange(w, dtype=torch.float32, device=device) + 0.5) / w
    yy, xx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([xx.reshape(-1), yy.reshape(-1)], dim=-1)


def aligned_reference_points(grid: BEVGrid, T_prev_from_curr: Tensor) -> Tensor:
    """Where each current BEV cell centre lies on the previous frame's BEV grid.

    Args:
        grid: the BEV grid (the same metric grid in both frames' vehicle LiDAR coordinates).
        T_prev_from_curr: (B, 4, 4) ego motion: current vehicle LiDAR frame -> previous one.

    Returns:
        (B, H * W, 2) normalised (x, y) on the previous grid (outside [0, 1] where it left the grid).
    """
    ref = bev_reference_points(grid, T_prev_from_curr.device).double()
    x = grid.x_min + ref[:, 0] * grid.size_x
    y = grid.y_min + ref[:, 1] * grid.size_y
    pts = torch.stack([x, y, torch.zeros_like(x), torch.ones_like(x)], dim=-1)  # (Q, 4)
    prev = torch.einsum("bij,qj->bqi", T_prev_from_curr.double(), pts)
    u = (prev[..., 0] - grid.x_min) / grid.size_x
    v = (prev[..., 1] - grid.y_min) / grid.size_y
    return torch.stack([u, v], dim=-1).float()


def _init_direction_bias(bias: Tensor, heads: int, groups: int, points: int) -> None:
    """Offsets bias: head m points along angle 2 pi m / M, point p at distance p + 1 (BEVFormer's init)."""
    theta = torch.arange(heads, dtype=torch.float32) * (2.0 * math.pi / heads)
    d = torch.stack([theta.cos(), theta.sin()], -1)
    d = d / d.abs().max(-1, keepdim=True).values  # (M, 2)
    grid = d.view(heads, 1, 1, 2).repeat(1, groups, points, 1)
    grid = grid * torch.arange(1, points + 1, dtype=torch.float32).view(1, 1, points, 1)
    with torch.no_grad():
        bias.copy_(grid.reshape(-1))


class TemporalSelfAttention(nn.Module):
    """Deformable self-attention over [previous BEV, current queries] (1 level, ``num_points`` per head)."""

    def __init__(self, embed_dims: int, num_heads: int, num_points: int, dropout: float = 0.0,
                 query_chunk: int | None = None) -> None:
        super().__init__()
        if embed_dims % num_heads:
            raise ValueError(f"embed_dims {embed_dims} must be divisible by num_heads {num_heads}")
        self.embed_dims, self.num_heads, self.num_points = embed_dims, num_heads, num_points
        self.query_chunk = query_chunk
        self.sampling_offsets = nn.Linear(2 * embed_dims, num_heads * QUEUE * num_points * 2)
        self.attention_weights = nn.Linear(2 * embed_dims, num_heads * QUEUE * num_points)
        self.value_proj = nn.Linear(embed_dims, embed_dims)
        self.output_proj = nn.Linear(embed_dims, embed_dims)
        self.dropout = Dropout(dropout)
        nn.init.zeros_(self.sampling_offsets.weight)
        _init_direction_bias(self.sampling_offsets.bias, num_heads, QUEUE, num_points)
        nn.init.zeros_(self.attention_weights.weight)
        nn.init.zeros_(self.attention_weights.bias)
        for lin in (self.value_proj, self.output_proj):
            nn.init.xavier_uniform_(lin.weight)
            nn.init.zeros_(lin.bias)

    def forward(self, query: Tensor, query_pos: Tensor, bev_shape: tuple[int, int], ref_curr: Tensor,
                prev_bev: Tensor | None = None, ref_prev: Tensor | None = None) -> Tensor:
        """One temporal self-attention (with its residual).

        Args:
            query: (B, Q, C) current BEV queries, Q = H * W row-major.
            query_pos: (B or 1, Q, C) positional encoding.
            bev_shape: (H, W).
            ref_curr: (Q, 2) normalised cell centres (:func:`bev_reference_points`).
            prev_bev: (B, Q, C) previous BEV or None (then the queries fill both queue entries).
            ref_prev: (B, Q, 2) aligned reference points on the previous grid
                (:func:`aligned_reference_points`); None = ``ref_curr`` (no ego motion).

        Returns:
            (B, Q, C).
        """
        b, q, c = query.shape
        h, w = bev_shape
        m, p = self.num_heads, self.num_points
        if prev_bev is None:
            prev_bev, ref_prev = query, None
        # reference points and offsets in float32 whatever the autocast dtype (sub-cell precision)
        ref_curr_b = ref_curr.float().unsqueeze(0).expand(b, q, 2)
        ref_prev_b = ref_curr_b if ref_prev is None else ref_prev.float()
        queue = torch.stack([prev_bev, query], dim=1)  # (B, 2, Q, C)
        value = self.value_proj(queue).reshape(b * QUEUE, q, m, c // m)
        x = torch.cat([prev_bev, query + query_pos], dim=-1)
        offsets = self.sampling_offsets(x).view(b, q, m, QUEUE, p, 2).permute(0, 3, 1, 2, 4, 5)
        weights = self.attention_weights(x).view(b, q, m, QUEUE, p).softmax(-1).permute(0, 3, 1, 2, 4)
        ref = torch.stack([ref_prev_b, ref_curr_b], dim=1)  # (B, 2, Q, 2)
        inv = torch.tensor([1.0 / w, 1.0 / h], dtype=torch.float32, device=query.device)
        # (B, 2, Q, M * P, 2): offsets in cells -> normalised, plus each queue entry's reference point
        loc = (offsets.float() * inv).reshape(b, QUEUE, q, m * p, 2) + ref.unsqueeze(3)
        shapes = torch.tensor([[h, w]], dtype=torch.long, device=query.device)
        out = ms_deform_attn(value, shapes, loc.reshape(b * QUEUE, q, m, 1, p, 2),
                             weights.reshape(b * QUEUE, q, m, 1, p), query_chunk=self.query_chunk)
        out = out.view(b, QUEUE, q, c).mean(1)
        return query + self.dropout(self.output_proj(out))
