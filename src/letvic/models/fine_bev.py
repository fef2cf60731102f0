"""A finer map for the heatmap and the decoder: the cooperative BEV upsampled to the vehicle side's finest
FPN level, plus a projection of that level (``DecoderConfig.fine_bev``), and optionally of the
infrastructure's finest level warped onto it (``DecoderConfig.fine_bev_infrastructure``).

The cooperative BEV of the ``small`` preset has 2.56 m cells (40 x 40 over 102.4 m): its queries are
what the encoder's cost scales with, so it stays coarse. The vehicle's finest FPN level has 1.6 m cells
(64 x 64 over the same range) - the map PointPillars' anchor head localises from. Bilinearly upsampling
the BEV to that level and adding ``Conv1x1(level)`` gives a map with the infrastructure's evidence of the
BEV and the vehicle's finer geometry; the BEV-heatmap queries are picked on it (finer cells, finer
birth anchors) and the decoder's deformable cross-attention reads it. The temporal self-attention
keeps the coarse BEV (it is what the next frame receives).

With the infrastructure term, every fine cell centre (at the middle of the BEV's height range) is mapped
through the side's ``T_side_from_veh`` into its LiDAR frame and its finest level is sampled there
(bilinear, zero outside its range or where the sample has no infrastructure frame); a bias-free
projection of that, times ``1 + Linear(t_vehicle - t_side)`` per channel, is added. Both start at zero,
so a model trained without the term computes the same map until it learns it.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from letvic.geometry.bev_grid import BEVGrid
from letvic.models.attention_vic import (SideFeatures, height_anchor_points, inside_mask, normalise_to_grid,
                                         project_anchors)
from letvic.models.cec import sample_level


def fine_cell_centres(grid: BEVGrid, shape: tuple[int, int]) -> Tensor:
    """(h * w, 1, 3) float64 metres: centres of an h x w grid over ``grid``'s x, y range (row-major, rows =
    y), at the middle of its height range (one height anchor)."""
    h, w = shape
    return height_anchor_points(grid.with_cell((grid.size_x / w, grid.size_y / h)), 1)


class FineBEV(nn.Module):
    """(B, H * W, C) BEV + (B, C, h, w) vehicle level [+ the infrastructure side] -> (B, h * w, C) fine map
    (rows = y, cols = x).

    Both must cover the same metric range (checked by :class:`letvic.models.config.ModelConfig`). The
    projections start at zero, so the fine map starts as the upsampled BEV.

    Args:
        embed_dims: C.
        grid: the BEV's range (= the vehicle level's, in x, y), vehicle LiDAR frame.
        infrastructure: also add the warped infrastructure level (``DecoderConfig.fine_bev_infrastructure``).
    """

    def __init__(self, embed_dims: int, grid: BEVGrid, infrastructure: bool = False) -> None:
        super().__init__()
        self.grid = grid
        self.proj = nn.Conv2d(embed_dims, embed_dims, 1)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)
        self.infrastructure = None
        if infrastructure:
            self.infrastructure = nn.ModuleDict({"proj": nn.Linear(embed_dims, embed_dims, bias=False),
                                                 "time_gain": nn.Linear(1, embed_dims)})
            for p in self.infrastructure.parameters():
                nn.init.zeros_(p)
        self._centres: dict[tuple[int, int], Tensor] = {}

    def forward(self, bev: Tensor, bev_shape: tuple[int, int], level: Tensor,
                other: SideFeatures | None = None) -> Tensor:
        """``other``: the infrastructure side (its ``levels[0]``, grid, transform, time offset, presence);
        ignored unless built with ``infrastructure``."""
        b, _, c = bev.shape
        h, w = bev_shape
        grid = bev.transpose(1, 2).reshape(b, c, h, w)  # a channels-last view of the BEV
        up = F.interpolate(grid, size=tuple(level.shape[-2:]), mode="bilinear", align_corners=False)
        # the 1 x 1 projection as a linear map over channels-last rows: the same weights and sum, without the
        # layout copies (forward and backward) of a batch-1 convolution on a channels-last map
        lateral = F.linear(level.to(up.dtype).permute(0, 2, 3, 1), self.proj.weight.flatten(1), self.proj.bias)
        fine = up.permute(0, 2, 3, 1).reshape(b, -1, c) + lateral.reshape(b, -1, c)  # (B, h * w, C)
        if self.infrastructure is None or other is None:
            return fine
        return fine + self._infrastructure_term(other, tuple(level.shape[-2:]), fine.dtype)

    def _infrastructure_term(self, side: SideFeatures, shape: tuple[int, int], dtype: torch.dtype) -> Tensor:
        """(B, h * w, C): the side's projected finest level at the fine cell centres (zero where unseen)."""
        source = side.levels[0]
        b, device = source.shape[0], source.device
        centres = self._centres.get(shape)
        if centres is None:
            centres = self._centres[shape] = fine_cell_centres(self.grid, shape)
        xy = project_anchors(centres, side.T_side_from_veh.to(device))  # (B, h*w, 1, 2) metres, side frame
        uv = normalise_to_grid(xy, side.grid)
        seen = inside_mask(uv)  # (B, h*w)
        if side.valid is not None:
            seen = seen & side.valid.to(device=device, dtype=torch.bool)[:, None]
        sampled = sample_level(source.to(dtype), uv[:, :, 0]) * seen.unsqueeze(-1).to(dtype)  # (B, h*w, C)
        dt = side.time_offset_s.to(device=device, dtype=dtype).view(b, 1, 1)
        gain = 1.0 + self.infrastructure["time_gain"](dt)  # (B, 1, C)
        return self.infrastructure["proj"](sampled) * gain
