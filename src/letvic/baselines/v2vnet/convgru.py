"""A convolutional GRU cell (Ballas et al. 2016), V2VNet's node update.

``forward(x (B, C_in, H, W), h (B, C, H, W)) -> h' (B, C, H, W)``:
``z, r = sigmoid(conv([x, h]))``, ``n = tanh(conv([x, r * h]))``, ``h' = (1 - z) * h + z * n``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class ConvGRUCell(nn.Module):
    """One ConvGRU cell with ``kernel`` x ``kernel`` convolutions (same padding)."""

    def __init__(self, in_channels: int, hidden_channels: int, kernel: int = 3) -> None:
        super().__init__()
        self.gates = nn.Conv2d(in_channels + hidden_channels, 2 * hidden_channels, kernel, padding=kernel // 2)
        self.candidate = nn.Conv2d(in_channels + hidden_channels, hidden_channels, kernel, padding=kernel // 2)

    def forward(self, x: Tensor, h: Tensor) -> Tensor:
        z, r = torch.sigmoid(self.gates(torch.cat([x, h], 1))).chunk(2, dim=1)
        n = torch.tanh(self.candidate(torch.cat([x, r * h], 1)))
        return (1 - z) * h + z * n
