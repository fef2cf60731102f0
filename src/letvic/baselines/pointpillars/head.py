"""The SSD-style anchor head of PointPillars: per anchor a class logit, 7 box residuals, 2 direction logits.

Three 1x1 convolutions on the head's feature map (the trunk's finest FPN level). Outputs are
flattened in the anchor order of :mod:`letvic.baselines.pointpillars.anchors` (row, col, slot). The
class bias starts at the prior probability 0.01 (focal-loss initialisation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from torch import Tensor, nn


@dataclass
class HeadOutput:
    """Raw head outputs of B maps, N = H * W * A anchors each.

    Attributes:
        cls_logits: (B, N) logit of each anchor's own class.
        box_deltas: (B, N, 7) SECOND residuals (see :mod:`.box_coder`).
        dir_logits: (B, N, 2) direction-bin logits.
    """

    cls_logits: Tensor
    box_deltas: Tensor
    dir_logits: Tensor


class AnchorHead(nn.Module):
    """(B, C, H, W) features -> :class:`HeadOutput` for ``per_location`` anchors per cell."""

    def __init__(self, in_channels: int, per_location: int, prior: float = 0.01) -> None:
        super().__init__()
        self.per_location = per_location
        self.cls = nn.Conv2d(in_channels, per_location, 1)
        self.box = nn.Conv2d(in_channels, per_location * 7, 1)
        self.dir = nn.Conv2d(in_channels, per_location * 2, 1)
        for conv in (self.cls, self.box, self.dir):
            nn.init.normal_(conv.weight, std=0.01)
            nn.init.zeros_(conv.bias)
        nn.init.constant_(self.cls.bias, -math.log((1 - prior) / prior))

    def forward(self, features: Tensor) -> HeadOutput:
        b = features.shape[0]
        a = self.per_location

        def flat(x: Tensor, k: int) -> Tensor:  # (B, A * k, H, W) -> (B, H * W * A, k)
            h, w = x.shape[-2:]
            return x.view(b, a, k, h, w).permute(0, 3, 4, 1, 2).reshape(b, h * w * a, k)

        return HeadOutput(flat(self.cls(features), 1).squeeze(-1), flat(self.box(features), 7),
                          flat(self.dir(features), 2))
