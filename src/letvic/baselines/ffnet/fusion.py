"""FFNet's fusion of the vehicle map with the warped infrastructure map (the release's
``PixelWeightedFusion`` after a concatenation).

``[vehicle, infrastructure x coverage, coverage]`` (2C + 1 channels) -> Conv3x3 (-> C) + BN + ReLU.
It fits :class:`letvic.baselines.pointpillars.fusion.BEVFusion`; a frame without infrastructure
passes zeros for it (the same path: vehicle-only features).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class FlowFusion(nn.Module):
    """``forward(vehicle (B, C, H, W), infrastructure (B, C, H, W) | None, coverage (B, 1, H, W) | None)``."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(2 * channels + 1, channels, 3, padding=1, bias=False),
                                 nn.BatchNorm2d(channels), nn.ReLU(inplace=True))

    def forward(self, vehicle: Tensor, infrastructure: Tensor | None, coverage: Tensor | None) -> Tensor:
        if infrastructure is None:
            infrastructure = torch.zeros_like(vehicle)
            coverage = vehicle.new_zeros(vehicle.shape[0], 1, *vehicle.shape[-2:])
        return self.net(torch.cat([vehicle, infrastructure * coverage, coverage], dim=1))
