"""A finer map for the heatmap and the decoder: the cooperative BEV upsampled to the vehicle side's finest
FPN level, plus a projection of that level (``DecoderConfig.fine_bev``).

The cooperative BEV of the ``small`` preset has 2.56 m cells (40 x 40 over 102.4 m): its queries are
what the encoder's cost scales with, so it stays coarse. The vehicle's finest FPN level has 1.6 m cells
(64 x 64 over the same range) - the map PointPillars' anchor head localises from. Bilinearly upsampling
the BEV to that level and adding ``Conv1x1(level)`` gives a map with the infrastructure's evidence of the
BEV and the vehicle's finer geometry; the BEV-heatmap queries are picked on it (finer cells, finer
birth anchors) and the decoder's deformable cross-attention reads it. The temporal self-attention
keeps the coarse BEV (it is what the next frame receives).
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor, nn


class FineBEV(nn.Module):
    """(1, H * W, C) BEV + (1, C, h, w) vehicle level -> (1, h * w, C) fine map (rows = y, cols = x).

    Both must cover the same metric range (checked by :class:`letvic.models.letvic.LETVIC`). The
    projection starts at zero, so the fine map starts as the upsampled BEV.
    """

    def __init__(self, embed_dims: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(embed_dims, embed_dims, 1)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, bev: Tensor, bev_shape: tuple[int, int], level: Tensor) -> Tensor:
        b, _, c = bev.shape
        h, w = bev_shape
        grid = bev.transpose(1, 2).reshape(b, c, h, w)
        up = F.interpolate(grid, size=tuple(level.shape[-2:]), mode="bilinear", align_corners=False)
        return (up + self.proj(level.to(up.dtype))).flatten(2).transpose(1, 2)
