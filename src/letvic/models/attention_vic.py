"""VIC Cross-Attention (paper Eq. 2): BEV queries sample the multi-level features of each side.

For BEV query ``q`` (cell centre (x, y) in the vehicle LiDAR frame) ``K`` height anchors z_k, evenly
between the BEV range's z_min and z_max (cell centres of K equal slices), give 3-D reference points.
Each side projects them through its ``T_side_from_veh`` into its own LiDAR frame, adds its
Calibration Error Compensation offset (metres, :mod:`letvic.models.cec`) and normalises by its OWN
range: ``u = (x - x_min) / (x_max - x_min)``, ``v`` likewise. Deformable attention (M heads, L levels,
``cross_points`` per head and level, split evenly over the K anchors as in BEVFormer) samples each
side with the SAME offsets and weights (predicted from query + pos) but that side's reference points.
A non-vehicle side whose K reference points all fall outside (0, 1)^2 (or which is absent for that
sample, ``SideFeatures.valid``) is masked; the output is ``(veh + sum_s mask_s * side_s) / (1 + sum_s
mask_s)``, then projected and added to the query. Queries no frame of a side sees are not sampled.
With a side gate (``BEVEncoderConfig.side_gate``) the fixed mean becomes, per head, a softmax over the
unmasked sides of ``Linear(query + pos)`` (zero-initialised, so it starts as the mean). With a content gate
(``BEVEncoderConfig.content_gate``) the logits of side ``s`` are ``Linear(sampled_s) + bias_s`` instead - what
that side sampled for the query, so a query can lean away from a side whose sample holds nothing of its object
(an object only the vehicle sees); also zero-initialised.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from letvic.geometry.bev_grid import BEVGrid
from letvic.models.attention_tsa import _init_direction_bias
from letvic.models.cec import CalibrationCompensation, sample_level
from letvic.ops.deform_attn import ms_deform_attn
from letvic.ops.dropout import Dropout


@dataclass
class SideFeatures:
    """One side's input to the BEV encoder.

    Attributes:
        levels: L maps (B, C, H_l, W_l), each covering the side's whole ``grid`` range (FPN output).
        grid: that side's point-cloud range (its pillar grid), in its own LiDAR frame.
        T_side_from_veh: (B, 4, 4) vehicle LiDAR frame -> this side's LiDAR frame (identity for the
            vehicle itself).
        time_offset_s: (B,) seconds, ``t_vehicle - t_side`` (0 for the vehicle, >= 0 with latency).
        valid: (B,) bool, False where this sample has no frame of this side; None = all present.
    """

    levels: list[Tensor]
    grid: BEVGrid
    T_side_from_veh: Tensor
    time_offset_s: Tensor
    valid: Tensor | None = None


@dataclass
class ProjectedSide:
    """A side's flattened values and its uncorrected reference points, shared by all encoder layers.

    Attributes:
        value: (B, S, C) flattened levels (row-major, finest first) with side / level / time embeddings.
        spatial_shapes: (L, 2) long (H_l, W_l).
        ref_xy: (B, Q, K, 2) metres, the height-anchor reference points in this side's LiDAR frame.
        grid: the side's range.
        valid: (B,) bool.
    """

    value: Tensor
    spatial_shapes: Tensor
    ref_xy: Tensor
    grid: BEVGrid
    valid: Tensor

    def normalise(self, offsets_m: Tensor | None) -> Tensor:
        """(B, Q, K, 2) pseudo-image (u, v) after adding the (B, Q, 2) metric CEC offsets."""
        xy = self.ref_xy if offsets_m is None else self.ref_xy + offsets_m.unsqueeze(2).to(self.ref_xy.dtype)
        return normalise_to_grid(xy, self.grid)


def normalise_to_grid(xy: Tensor, grid: BEVGrid) -> Tensor:
    """(..., 2) metres in a side's frame -> (..., 2) normalised (u, v) over that side's own range (0 / 1 = its
    outer edges)."""
    return torch.stack([(xy[..., 0] - grid.x_min) / grid.size_x, (xy[..., 1] - grid.y_min) / grid.size_y], dim=-1)


def height_anchor_points(grid: BEVGrid, anchors: int) -> Tensor:
    """(H * W, K, 3) float64 metres: BEV cell centres (row-major) at K heights evenly in (z_min, z_max)."""
    h, w = grid.shape
    xs = grid.x_min + (torch.arange(w, dtype=torch.float64) + 0.5) * grid.cell_x
    ys = grid.y_min + (torch.arange(h, dtype=torch.float64) + 0.5) * grid.cell_y
    zs = grid.z_min + (torch.arange(anchors, dtype=torch.float64) + 0.5) * (grid.z_max - grid.z_min) / anchors
    yy, xx = torch.meshgrid(ys, xs, indexing="ij")
    q = h * w
    return torch.stack([xx.reshape(q, 1).expand(q, anchors), yy.reshape(q, 1).expand(q, anchors),
                        zs.view(1, anchors).expand(q, anchors)], dim=-1)


def project_anchors(anchors_veh: Tensor, T_side_from_veh: Tensor) -> Tensor:
    """(Q, K, 3) vehicle-frame points -> (B, Q, K, 2) float32 x, y metres in the side frame."""
    T = T_side_from_veh.to(torch.float64)
    xyz = torch.einsum("bij,qkj->bqki", T[:, :3, :3], anchors_veh.to(T.device)) + T[:, None, None, :3, 3]
    return xyz[..., :2].float()


def inside_mask(uv: Tensor) -> Tensor:
    """(B, Q, K, 2) normalised points -> (B, Q) bool: some anchor falls strictly inside (0, 1)^2."""
    return ((uv > 0) & (uv < 1)).all(-1).any(-1)


class VICCrossAttention(nn.Module):
    """Multi-side, multi-level deformable cross-attention of BEV queries (one encoder layer's)."""

    def __init__(self, embed_dims: int, num_heads: int, num_levels: int, num_points: int, height_anchors: int,
                 dropout: float = 0.0, query_chunk: int | None = None, side_gate_sides: int = 0,
                 content_gate_sides: int = 0, side_scale: bool = False) -> None:
        """``side_gate_sides`` / ``content_gate_sides``: the most sides a side gate (logits from the query) / a
        content gate (logits from each side's sample) weighs; 0: no such gate. ``side_scale``: the two sides
        combined as ``v + m x (a * i - b * v)`` (``BEVEncoderConfig.side_scale``). At most one of the three."""
        super().__init__()
        if embed_dims % num_heads:
            raise ValueError(f"embed_dims {embed_dims} must be divisible by num_heads {num_heads}")
        if num_points % height_anchors:
            raise ValueError(f"cross_points {num_points} must be a multiple of height_anchors {height_anchors} "
                             "(points are split evenly over the anchors)")
        self.embed_dims, self.num_heads, self.num_levels = embed_dims, num_heads, num_levels
        self.num_points, self.height_anchors = num_points, height_anchors
        self.query_chunk = query_chunk
        self.sampling_offsets = nn.Linear(embed_dims, num_heads * num_levels * num_points * 2)
        self.attention_weights = nn.Linear(embed_dims, num_heads * num_levels * num_points)
        self.value_proj = nn.Linear(embed_dims, embed_dims)
        self.output_proj = nn.Linear(embed_dims, embed_dims)
        self.dropout = Dropout(dropout)
        if bool(side_gate_sides) + bool(content_gate_sides) + side_scale > 1:
            raise ValueError("a side gate, a content gate and a side scale exclude each other")
        self.side_gate = nn.Linear(embed_dims, side_gate_sides * num_heads) if side_gate_sides else None
        self.content_gate = nn.Linear(embed_dims, num_heads) if content_gate_sides else None
        self.content_gate_bias = (nn.Parameter(torch.zeros(content_gate_sides, num_heads)) if content_gate_sides
                                  else None)
        # (2, C): row 0 b (taken off the vehicle's sample), row 1 a (the infrastructure's); 0.5: the mean
        self.side_scale = nn.Parameter(torch.full((2, embed_dims), 0.5)) if side_scale else None
        for gate in (self.side_gate, self.content_gate):
            if gate is not None:
                nn.init.zeros_(gate.weight)
                nn.init.zeros_(gate.bias)
        nn.init.zeros_(self.sampling_offsets.weight)
        _init_direction_bias(self.sampling_offsets.bias, num_heads, num_levels, num_points)
        nn.init.zeros_(self.attention_weights.weight)
        nn.init.zeros_(self.attention_weights.bias)
        for lin in (self.value_proj, self.output_proj):
            nn.init.xavier_uniform_(lin.weight)
            nn.init.zeros_(lin.bias)

    def sampling_locations(self, offsets: Tensor, uv: Tensor, spatial_shapes: Tensor) -> Tensor:
        """Offsets (B, Q, M, L, P, 2) in level pixels + anchors (B, Q, K, 2) -> (B, Q, M, L, P, 2) normalised."""
        b, q, m, n_levels, p, _ = offsets.shape
        k = self.height_anchors
        # float32 whatever the autocast dtype: bfloat16 cannot resolve a cell of a 256-cell map.
        # 1 / (W, H) per (level, point), full trailing shape: the product broadcasts over (B, Q, M) only
        inv = (1.0 / spatial_shapes.flip(-1).float()).view(n_levels, 1, 2).expand(n_levels, p, 2).contiguous()
        off = (offsets.float() * inv).view(b, q, m * n_levels * (p // k), k * 2)
        return (off + uv.float().reshape(b, q, 1, k * 2)).view(b, q, m, n_levels, p, 2)

    def forward(self, query: Tensor, query_pos: Tensor, sides: list[ProjectedSide],
                cec: CalibrationCompensation | None = None) -> Tensor:
        """One VIC cross-attention (with its residual).

        Args:
            query: (B, Q, C) BEV queries.
            query_pos: (B or 1, Q, C) positional encoding.
            sides: projected sides, vehicle first (its mask is always 1).
            cec: calibration error compensation (None = no offsets).

        Returns:
            (B, Q, C).
        """
        b, q, c = query.shape
        m, n_levels, p = self.num_heads, self.num_levels, self.num_points
        qp = query + query_pos
        offsets = self.sampling_offsets(qp).view(b, q, m, n_levels, p, 2)
        weights = self.attention_weights(qp).view(b, q, m, n_levels * p).softmax(-1).view(b, q, m, n_levels, p)
        cec_off = None
        if cec is not None:
            sampled = None
            if cec.needs_features:
                sampled = []
                for i, side in enumerate(sides):
                    uv0 = side.normalise(None)
                    h0, w0 = side.spatial_shapes[0].tolist()
                    lvl0 = side.value[:, : h0 * w0].transpose(1, 2).reshape(b, c, h0, w0)
                    f = sample_level(lvl0, uv0.mean(2))
                    if i > 0:
                        f = f * (inside_mask(uv0) & side.valid[:, None]).unsqueeze(-1).to(f.dtype)
                    sampled.append(f.to(query.dtype))
            cec_off = cec(qp, sampled)  # (B, Q, S, 2) or None
        outs, masks = [], []
        for i, side in enumerate(sides):
            uv = side.normalise(None if cec_off is None else cec_off[:, :, i])
            if i == 0:
                mask = torch.ones(b, q, dtype=torch.bool, device=query.device)
            else:
                mask = inside_mask(uv) & side.valid.to(query.device)[:, None]
            if not bool(mask.any()):
                continue
            value = self.value_proj(side.value).view(b, -1, m, c // m)
            loc = self.sampling_locations(offsets, uv, side.spatial_shapes)
            if bool(mask.all()):
                out = ms_deform_attn(value, side.spatial_shapes, loc, weights, query_chunk=self.query_chunk)
            else:  # sample only the queries some sample of the batch sees
                idx = mask.any(0).nonzero().squeeze(1)
                part = ms_deform_attn(value, side.spatial_shapes, loc[:, idx], weights[:, idx],
                                      query_chunk=self.query_chunk)
                out = part.new_zeros(b, q, c).index_copy(1, idx, part)
            outs.append(out.to(query.dtype))
            masks.append(mask)
        return query + self.dropout(self.output_proj(self._combine(qp, outs, masks)))

    def _combine(self, qp: Tensor, outs: list[Tensor], masks: list[Tensor]) -> Tensor:
        """Per query, the mean of the sides that see it, with a gate their softmax-weighted sum per head, with
        the side scale ``v + m x (a * i - b * v)``. outs: (B, Q, C) per sampled side (vehicle first), masks:
        (B, Q) bool."""
        if self.side_scale is not None and len(outs) == 2:
            seen = masks[1].unsqueeze(-1).to(outs[0].dtype)
            b_veh, a_inf = self.side_scale.to(outs[0].dtype)
            return outs[0] + seen * (a_inf * outs[1] - b_veh * outs[0])
        if (self.side_gate is None and self.content_gate is None) or len(outs) == 1:
            acc, count = outs[0], masks[0].unsqueeze(-1).to(outs[0].dtype)
            for out, mask in zip(outs[1:], masks[1:]):
                maskf = mask.unsqueeze(-1).to(out.dtype)
                acc, count = acc + maskf * out, count + maskf
            return acc / count.clamp(min=1.0)
        b, q, c = outs[0].shape
        m, n = self.num_heads, len(outs)
        if self.side_gate is not None:
            if n * m > self.side_gate.out_features:
                raise ValueError(f"the side gate weighs at most {self.side_gate.out_features // m} sides, got {n}")
            logits = self.side_gate(qp).view(b, q, -1, m)[:, :, :n]  # (B, Q, S, M)
        else:
            assert self.content_gate is not None and self.content_gate_bias is not None
            if n > self.content_gate_bias.shape[0]:
                raise ValueError(f"the content gate weighs at most {self.content_gate_bias.shape[0]} sides, got {n}")
            logits = torch.stack([self.content_gate(o) for o in outs], dim=2) + self.content_gate_bias[:n]
        seen = torch.stack(masks, dim=2).unsqueeze(-1)  # (B, Q, S, 1)
        w = logits.float().masked_fill(~seen, float("-inf")).softmax(2).to(outs[0].dtype)
        stacked = torch.stack(outs, dim=2).view(b, q, n, m, c // m)
        return (stacked * w.unsqueeze(-1)).sum(2).reshape(b, q, c)
