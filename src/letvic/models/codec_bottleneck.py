"""The codec's learned channel bottleneck: per sent FPN level a 1x1 conv C -> k on the infrastructure side
(with a 1x1 conv C -> 1 foreground-confidence head beside it) and a 1x1 conv k -> C back on the vehicle
side; :meth:`ChannelBottleneck.fit_pca` starts both from the maps' principal components.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn


class ChannelBottleneck(nn.Module):
    """The bottleneck of one codec: ``levels`` pairs of 1x1 convs (and confidence heads).

    Args:
        channels: C, the FPN channels. code_channels: k. levels: how many levels are sent.
    """

    def __init__(self, channels: int, code_channels: int, levels: int) -> None:
        super().__init__()
        self.encoders = nn.ModuleList(nn.Conv2d(channels, code_channels, 1) for _ in range(levels))
        self.decoders = nn.ModuleList(nn.Conv2d(code_channels, channels, 1) for _ in range(levels))
        self.confidence = nn.ModuleList(nn.Conv2d(channels, 1, 1) for _ in range(levels))
        for head in self.confidence:  # start with every cell at sigmoid(0.5) = 0.62: above the presets' thresholds,
            nn.init.zeros_(head.weight)  # near enough for a short fine-tune to move cells below them
            nn.init.constant_(head.bias, 0.5)

    def encode(self, i: int, x: Tensor) -> Tensor:
        """The i-th sent level's map (1, C, H, W) -> its code (1, k, H, W)."""
        return self.encoders[i](x)

    def decode(self, i: int, code: Tensor) -> Tensor:
        """A code (1, k, H, W) -> the map (1, C, H, W) of the i-th sent level."""
        return self.decoders[i](code)

    def foreground(self, i: int, x: Tensor) -> Tensor:
        """(1, C, H, W) -> (H, W) confidence in (0, 1) that a cell is worth sending."""
        return torch.sigmoid(self.confidence[i](x))[0, 0]

    @torch.no_grad()
    def fit_pca(self, i: int, samples: Tensor) -> float:
        """Set level i's encoder / decoder to the top-k principal components of ``samples`` (n, C) float
        feature vectors (encoder: project the centred vector; decoder: back, plus the mean), the best linear
        k-channel reconstruction of them. Returns the fraction of the variance the k components keep."""
        x = samples.double()
        mean = x.mean(0)
        cov = (x - mean).T @ (x - mean) / max(1, x.shape[0] - 1)
        eigenvalues, vectors = torch.linalg.eigh(cov)  # ascending
        k = self.encoders[i].out_channels
        basis = vectors[:, -k:].flip(1)  # (C, k), largest first
        enc, dec = self.encoders[i], self.decoders[i]
        enc.weight.copy_(basis.T[:, :, None, None].to(enc.weight.dtype))
        enc.bias.copy_((-(basis.T @ mean)).to(enc.bias.dtype))
        dec.weight.copy_(basis[:, :, None, None].to(dec.weight.dtype))
        dec.bias.copy_(mean.to(dec.bias.dtype))
        total = float(eigenvalues.clamp(min=0).sum())
        return float(eigenvalues[-k:].clamp(min=0).sum()) / total if total > 0 else 1.0
