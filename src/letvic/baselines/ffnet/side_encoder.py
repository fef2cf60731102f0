"""One agent's PointPillars feature extractor in FFNet: its own pillar net and its own trunk.

FFNet (as released) gives the vehicle and the infrastructure separate weights; this class is
instantiated once per agent role. ``forward(points (N, 4)) -> (1, C, H, W)``: the pillar canvas
through SECOND + FPN, the finest level (the head grid, stride ``trunk.stage_strides[0]``).
``canvas`` and ``features`` expose the two halves (the flow generator reads canvases).
"""

from __future__ import annotations

from torch import Tensor, nn

from letvic.models.config import PillarConfig, TrunkConfig
from letvic.models.pillars import PillarEncoder
from letvic.models.trunk import BEVTrunk


class SideEncoder(nn.Module):
    """Points of one sweep -> its finest FPN map (see the module docstring)."""

    def __init__(self, pillars: PillarConfig, trunk: TrunkConfig) -> None:
        super().__init__()
        self.pillars = PillarEncoder(pillars)
        self.trunk = BEVTrunk(trunk, pillars.out_channels)

    def canvas(self, points: Tensor) -> Tensor:
        """(N, 4) points (metres, intensity) -> (1, C_pillar, H_c, W_c) pillar canvas."""
        return self.pillars([points])

    def features(self, canvas: Tensor) -> Tensor:
        """(B, C_pillar, H_c, W_c) canvas -> (B, fpn_channels, H, W) finest FPN level."""
        return self.trunk(canvas)[0]

    def forward(self, points: Tensor) -> Tensor:
        return self.features(self.canvas(points))
