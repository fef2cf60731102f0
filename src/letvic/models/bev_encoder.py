"""Cooperative BEV encoder: learned BEV queries refined by N post-norm layers of
Temporal Self-Attention -> LayerNorm -> VIC Cross-Attention -> LayerNorm -> FFN -> LayerNorm.

Inputs are the multi-level features of each side (:class:`SideFeatures`, vehicle first; a frame
without infrastructure simply passes the vehicle alone - LET-V is the same path), the previous
frame's BEV and the ego motion ``T_prev_from_curr`` between the two vehicle LiDAR frames.

Before the layers, each side's levels are flattened (row-major, finest first) and receive a learned
per-side embedding, a learned per-level embedding and an MLP embedding of the side's RELATIVE time
``t_vehicle - t_side`` in seconds (the release feeds raw absolute microseconds). The reference
points (height anchors projected into each side) are computed once per frame; Calibration Error
Compensation (one module for all layers) corrects them inside every layer.

Output BEV: (B, H * W, C), row-major on ``cfg.grid`` (row = y, col = x, vehicle LiDAR frame); to read it
as a map, ``bev.transpose(1, 2).reshape(B, C, H, W)``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from letvic.models.attention_tsa import TemporalSelfAttention, aligned_reference_points, bev_reference_points
from letvic.models.attention_vic import (ProjectedSide, SideFeatures, VICCrossAttention, height_anchor_points,
                                         project_anchors)
from letvic.models.cec import CalibrationCompensation
from letvic.models.config import BEVEncoderConfig
from letvic.ops.dropout import Dropout

__all__ = ["BEVEncoder", "BEVEncoderLayer", "SideFeatures"]


class BEVEncoderLayer(nn.Module):
    """TSA -> LN -> VIC cross-attention -> LN -> FFN -> LN (post-norm, residuals inside each block)."""

    def __init__(self, cfg: BEVEncoderConfig, num_levels: int) -> None:
        super().__init__()
        c = cfg.embed_dims
        self.self_attn = TemporalSelfAttention(c, cfg.num_heads, cfg.tsa_points, cfg.dropout, cfg.query_chunk)
        self.norm1 = nn.LayerNorm(c)
        self.cross_attn = VICCrossAttention(c, cfg.num_heads, num_levels, cfg.cross_points, cfg.height_anchors,
                                            cfg.dropout, cfg.query_chunk, side_gate_sides=2 if cfg.side_gate else 0,
                                            content_gate_sides=2 if cfg.content_gate else 0,
                                            side_scale=cfg.side_scale)
        self.norm2 = nn.LayerNorm(c)
        self.ffn = nn.Sequential(nn.Linear(c, cfg.ffn_dims), nn.ReLU(inplace=True), Dropout(cfg.dropout),
                                 nn.Linear(cfg.ffn_dims, c), Dropout(cfg.dropout))
        self.norm3 = nn.LayerNorm(c)

    def forward(self, query: Tensor, query_pos: Tensor, bev_shape: tuple[int, int], ref_2d: Tensor,
                prev_bev: Tensor | None, ref_prev: Tensor | None, sides: list[ProjectedSide],
                cec: CalibrationCompensation) -> Tensor:
        """(B, Q, C) -> (B, Q, C); see :class:`TemporalSelfAttention` and :class:`VICCrossAttention`."""
        x = self.norm1(self.self_attn(query, query_pos, bev_shape, ref_2d, prev_bev, ref_prev))
        x = self.norm2(self.cross_attn(x, query_pos, sides, cec))
        return self.norm3(x + self.ffn(x))


class BEVEncoder(nn.Module):
    """Learned BEV queries + positional encoding, refined by ``cfg.num_layers`` encoder layers.

    Args:
        cfg: encoder configuration (grid, widths, heads, points, anchors, CEC mode).
        num_levels: feature levels per side (the trunk's ``num_levels``).
        num_sides: maximum number of sides (2: vehicle and infrastructure).
    """

    def __init__(self, cfg: BEVEncoderConfig, num_levels: int, num_sides: int = 2) -> None:
        super().__init__()
        c = cfg.embed_dims
        if c % 2:
            raise ValueError(f"embed_dims must be even for the row / column positional encoding, got {c}")
        self.cfg, self.num_levels, self.num_sides = cfg, num_levels, num_sides
        self.grid = cfg.grid
        h, w = self.grid.shape
        self.bev_queries = nn.Parameter(torch.empty(h * w, c))
        self.row_embed = nn.Parameter(torch.empty(h, c // 2))
        self.col_embed = nn.Parameter(torch.empty(w, c // 2))
        self.side_embed = nn.Parameter(torch.empty(num_sides, c))
        self.level_embed = nn.Parameter(torch.empty(num_levels, c))
        self.time_embed = nn.Sequential(nn.Linear(1, c), nn.ReLU(inplace=True), nn.Linear(c, c))
        self.cec = CalibrationCompensation(cfg.cec, num_sides, h * w, c)
        self.layers = nn.ModuleList(BEVEncoderLayer(cfg, num_levels) for _ in range(cfg.num_layers))
        self.register_buffer("ref_2d", bev_reference_points(self.grid), persistent=False)
        self.register_buffer("anchors_veh", height_anchor_points(self.grid, cfg.height_anchors), persistent=False)
        for p in (self.bev_queries, self.side_embed, self.level_embed):
            nn.init.normal_(p)
        nn.init.uniform_(self.row_embed)
        nn.init.uniform_(self.col_embed)

    @property
    def bev_shape(self) -> tuple[int, int]:
        return self.grid.shape

    def positional_encoding(self) -> Tensor:
        """(H * W, C): [column embedding, row embedding] of every cell, row-major."""
        h, w = self.grid.shape
        pos = torch.cat([self.col_embed.unsqueeze(0).expand(h, w, -1), self.row_embed.unsqueeze(1).expand(h, w, -1)],
                        dim=-1)
        return pos.reshape(h * w, -1)

    def project_side(self, index: int, side: SideFeatures) -> ProjectedSide:
        """Flatten one side's levels with its embeddings and project the height anchors into it."""
        if len(side.levels) != self.num_levels:
            raise ValueError(f"side {index} has {len(side.levels)} feature levels, the encoder expects "
                             f"{self.num_levels}")
        b = side.levels[0].shape[0]
        device = side.levels[0].device
        dt = side.time_offset_s.to(device=device, dtype=self.level_embed.dtype).view(b, 1)
        flat = []
        for lvl, x in enumerate(side.levels):
            if x.shape[1] != self.cfg.embed_dims:
                raise ValueError(f"side {index} level {lvl} has {x.shape[1]} channels, expected "
                                 f"{self.cfg.embed_dims}")
            flat.append(x.flatten(2).transpose(1, 2) + self.level_embed[lvl])
        value = torch.cat(flat, dim=1) + self.side_embed[index] + self.time_embed(dt).unsqueeze(1)
        shapes = torch.tensor([list(x.shape[-2:]) for x in side.levels], dtype=torch.long, device=device)
        valid = (torch.ones(b, dtype=torch.bool, device=device) if side.valid is None
                 else side.valid.to(device=device, dtype=torch.bool))
        ref_xy = project_anchors(self.anchors_veh, side.T_side_from_veh.to(device))
        return ProjectedSide(value=value, spatial_shapes=shapes, ref_xy=ref_xy, grid=side.grid, valid=valid)

    def forward(self, sides: list[SideFeatures], prev_bev: Tensor | None = None,
                T_prev_from_curr: Tensor | None = None) -> Tensor:
        """Encode one frame.

        Args:
            sides: vehicle first, then (optionally) the infrastructure; at most ``num_sides``.
            prev_bev: (B, H * W, C) the previous frame's BEV (detach it yourself), or None.
            T_prev_from_curr: (B, 4, 4) current vehicle LiDAR frame -> previous one; None = identity.

        Returns:
            (B, H * W, C) BEV features (row-major, row = y).
        """
        if not 1 <= len(sides) <= self.num_sides:
            raise ValueError(f"expected 1 to {self.num_sides} sides (vehicle first), got {len(sides)}")
        b = sides[0].levels[0].shape[0]
        projected = [self.project_side(i, s) for i, s in enumerate(sides)]
        query = self.bev_queries.unsqueeze(0).expand(b, -1, -1)
        pos = self.positional_encoding().unsqueeze(0)
        ref_prev = None
        if prev_bev is not None:
            if prev_bev.shape != query.shape:
                raise ValueError(f"prev_bev must be {tuple(query.shape)} (B, H*W, C), got {tuple(prev_bev.shape)}")
            if T_prev_from_curr is not None:
                ref_prev = aligned_reference_points(self.grid, T_prev_from_curr.to(query.device))
        for layer in self.layers:
            query = layer(query, pos, self.bev_shape, self.ref_2d, prev_bev, ref_prev, projected, self.cec)
        return query
