"""The track-query decoder: self-attention + deformable cross-attention into the BEV + FFN (post-norm),
with iterative refinement of each query's 3-D reference point after every layer.

Reference points are normalised to [0, 1] over the BEV range (x, y over ``bev_range``, z over its
height range); refinement adds the box head's centre entries in inverse-sigmoid space (the release,
Deformable-DETR / BEVFormer) or, with ``CenterRefinement.CELLS``, its x, y entries as offsets in BEV
cells, and detaches the result before the next layer. The first layer's reference is used as
given, so the Linear that predicts detect-query references learns through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from letvic.geometry.bev_grid import BEVGrid
from letvic.models.box_coder import CENTER_SLOTS
from letvic.models.config import CenterRefinement, DecoderConfig
from letvic.models.heads import DetectionHeads
from letvic.ops.deform_attn import ms_deform_attn
from letvic.ops.dropout import Dropout


def inverse_sigmoid(x: Tensor, eps: float = 1e-5) -> Tensor:
    """logit(x) with x clamped to [eps, 1 - eps]."""
    x = x.clamp(eps, 1.0 - eps)
    return torch.log(x / (1.0 - x))


def normalized_to_metric(ref: Tensor, grid: BEVGrid) -> Tensor:
    """(..., 3) references in [0, 1] -> (..., 3) metres in the BEV's frame."""
    lo = ref.new_tensor([grid.x_min, grid.y_min, grid.z_min])
    span = ref.new_tensor([grid.size_x, grid.size_y, grid.z_max - grid.z_min])
    return ref * span + lo


def metric_to_normalized(xyz: Tensor, grid: BEVGrid) -> Tensor:
    """(..., 3) metres -> (..., 3) normalised references (not clamped)."""
    lo = xyz.new_tensor([grid.x_min, grid.y_min, grid.z_min])
    span = xyz.new_tensor([grid.size_x, grid.size_y, grid.z_max - grid.z_min])
    return (xyz - lo) / span


class DeformableCrossAttention(nn.Module):
    """Single-scale deformable attention of queries into a BEV map (Deformable DETR's MSDeformAttn, 1 level).

    Offsets and weights are predicted from the query (with its position added); offsets are in cells
    of the map, softmax over the points of a head.
    """

    def __init__(self, embed_dims: int, num_heads: int, num_points: int, dropout: float = 0.0) -> None:
        super().__init__()
        if embed_dims % num_heads:
            raise ValueError(f"embed_dims {embed_dims} must be divisible by num_heads {num_heads}")
        self.num_heads, self.num_points = num_heads, num_points
        self.sampling_offsets = nn.Linear(embed_dims, num_heads * num_points * 2)
        self.attention_weights = nn.Linear(embed_dims, num_heads * num_points)
        self.value_proj = nn.Linear(embed_dims, embed_dims)
        self.output_proj = nn.Linear(embed_dims, embed_dims)
        self.dropout = Dropout(dropout)
        self._reset_parameters()

    def _reset_parameters(self) -> None:
        nn.init.zeros_(self.sampling_offsets.weight)
        theta = torch.arange(self.num_heads, dtype=torch.float32) * (2.0 * math.pi / self.num_heads)
        dirs = torch.stack([theta.cos(), theta.sin()], -1)
        dirs = dirs / dirs.abs().max(-1, keepdim=True).values
        bias = dirs[:, None, :] * torch.arange(1, self.num_points + 1, dtype=torch.float32)[None, :, None]
        with torch.no_grad():
            self.sampling_offsets.bias.copy_(bias.reshape(-1))
        nn.init.zeros_(self.attention_weights.weight)
        nn.init.zeros_(self.attention_weights.bias)
        nn.init.xavier_uniform_(self.value_proj.weight)
        nn.init.zeros_(self.value_proj.bias)
        nn.init.xavier_uniform_(self.output_proj.weight)
        nn.init.zeros_(self.output_proj.bias)

    def forward(self, query: Tensor, reference_xy: Tensor, value: Tensor, spatial_shape: tuple[int, int]) -> Tensor:
        """
        Args:
            query: (B, N, C) queries with their positional embedding added.
            reference_xy: (B, N, 2) normalised (x, y) in [0, 1] over the map.
            value: (B, H * W, C) the BEV, row-major.
            spatial_shape: (H, W).

        Returns:
            (B, N, C) attended features (before the residual).
        """
        b, n, c = query.shape
        m, p = self.num_heads, self.num_points
        h, w = spatial_shape
        v = self.value_proj(value).view(b, h * w, m, c // m)
        offsets = self.sampling_offsets(query).view(b, n, m, 1, p, 2)
        weights = self.attention_weights(query).view(b, n, m, p).softmax(-1).view(b, n, m, 1, p)
        norm = torch.tensor([w, h], dtype=torch.float32, device=query.device)
        # float32 locations even under autocast: bfloat16 cannot hold sub-cell positions
        loc = reference_xy.float()[:, :, None, None, None, :] + offsets.float() / norm
        shapes = torch.tensor([[h, w]], dtype=torch.long, device=query.device)
        out = ms_deform_attn(v, shapes, loc, weights.float())
        return self.dropout(self.output_proj(out))


class DecoderLayer(nn.Module):
    """Self-attention -> LayerNorm -> deformable cross-attention -> LayerNorm -> FFN -> LayerNorm."""

    def __init__(self, embed_dims: int, num_heads: int, ffn_dims: int, num_points: int, dropout: float) -> None:
        super().__init__()
        self.self_attn = nn.MultiheadAttention(embed_dims, num_heads, dropout=dropout, batch_first=True)
        self.cross_attn = DeformableCrossAttention(embed_dims, num_heads, num_points, dropout)
        self.ffn = nn.Sequential(nn.Linear(embed_dims, ffn_dims), nn.ReLU(inplace=True), Dropout(dropout),
                                 nn.Linear(ffn_dims, embed_dims), Dropout(dropout))
        self.norms = nn.ModuleList(nn.LayerNorm(embed_dims) for _ in range(3))
        self.dropout = Dropout(dropout)

    def forward(self, x: Tensor, pos: Tensor, reference: Tensor, bev: Tensor, bev_shape: tuple[int, int]) -> Tensor:
        """x, pos (B, N, C); reference (B, N, 3) normalised; bev (B, H * W, C) -> (B, N, C)."""
        q = x + pos
        x = self.norms[0](x + self.dropout(self.self_attn(q, q, x, need_weights=False)[0]))
        x = self.norms[1](x + self.cross_attn(x + pos, reference[..., :2], bev, bev_shape))
        return self.norms[2](x + self.ffn(x))


@dataclass
class DecoderOutput:
    """Per-layer decoder results for N queries (batch B = 1 in the model).

    Attributes:
        hidden: (L, B, N, C) query features after each layer.
        class_logits: (L, B, N, K).
        box_codes: (L, B, N, 10) box codes with metric centres (entries 0, 1, 4) taken from the refined
            reference point of that layer (not detached, so the centre loss trains the box head).
        references: (L + 1, B, N, 3) normalised references: the input one, then after each layer.
    """

    hidden: Tensor
    class_logits: Tensor
    box_codes: Tensor
    references: Tensor


class TrackDecoder(nn.Module):
    """``num_layers`` :class:`DecoderLayer` with iterative reference refinement through the box heads."""

    def __init__(self, cfg: DecoderConfig, embed_dims: int, bev_grid: BEVGrid) -> None:
        super().__init__()
        self.grid = bev_grid
        self.refinement = cfg.refinement
        self.layers = nn.ModuleList(
            DecoderLayer(embed_dims, cfg.num_heads, cfg.ffn_dims, cfg.num_points, cfg.dropout)
            for _ in range(cfg.num_layers)
        )

    def forward(self, content: Tensor, pos: Tensor, reference: Tensor, bev: Tensor, bev_shape: tuple[int, int],
                heads: DetectionHeads) -> DecoderOutput:
        """
        Args:
            content: (B, N, C) query content; pos: (B, N, C) query position embedding.
            reference: (B, N, 3) normalised reference points in [0, 1].
            bev: (B, H * W, C) BEV features; bev_shape: (H, W).
            heads: one class / box head per layer (len(heads) == num_layers).

        Returns:
            :class:`DecoderOutput`.
        """
        if len(heads) != len(self.layers):
            raise ValueError(f"{len(heads)} head pairs for {len(self.layers)} decoder layers")
        slots = list(CENTER_SLOTS)
        x, ref = content, reference
        hidden, logits, codes, refs = [], [], [], [reference]
        for lvl, layer in enumerate(self.layers):
            x = layer(x, pos, ref, bev, bev_shape)
            raw = heads.box[lvl](x)
            new_ref = self.refine(ref, raw[..., slots], bev_shape)
            code = raw.clone()
            code[..., slots] = normalized_to_metric(new_ref, self.grid)
            hidden.append(x)
            logits.append(heads.cls[lvl](x))
            codes.append(code)
            ref = new_ref.detach()
            refs.append(ref)
        return DecoderOutput(torch.stack(hidden), torch.stack(logits), torch.stack(codes), torch.stack(refs))

    def refine(self, ref: Tensor, delta: Tensor, bev_shape: tuple[int, int]) -> Tensor:
        """(B, N, 3) normalised reference moved by the box head's (B, N, 3) centre entries (x, y, z)."""
        if self.refinement is CenterRefinement.INVERSE_SIGMOID:
            return torch.sigmoid(delta + inverse_sigmoid(ref))
        h, w = bev_shape
        xy = (ref[..., :2] + delta[..., :2] / delta.new_tensor([w, h])).clamp(0.0, 1.0)
        z = torch.sigmoid(delta[..., 2:] + inverse_sigmoid(ref[..., 2:]))
        return torch.cat([xy, z], -1)
