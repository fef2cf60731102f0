"""FFNet's feature-flow generator (infrastructure side) and the first-order extrapolation.

:class:`FlowGenerator` reads the pillar canvases of two consecutive infrastructure sweeps t0 < t1
(concatenated, 2 x C_pillar channels), runs its own SECOND + FPN trunk and its own compressor, and
sends the latent flow; the vehicle decodes it to a map-shaped flow (B, C, H, W) - the change of the
infrastructure map per (t1 - t0), signed (its decoder ends in a zero-initialised convolution, so an
untrained generator predicts no change). :func:`extrapolate` is the prediction at the vehicle's time:
``F_hat = F(t1) + flow * ratio`` with ``ratio = (t_vehicle - t1) / (t1 - t0)``, then rescaled to the
mean of F(t1) (the release's renormalisation; the scale factor carries no gradient).
:func:`flow_loss` is the self-supervised objective of stage 2: ``(1 - cos(F_hat, F(t2)))**2`` per
sample over the flattened maps, the targets detached (no labels).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from letvic.baselines.ffnet.compressor import MapCompressor
from letvic.baselines.ffnet.config import CompressorConfig
from letvic.models.config import TrunkConfig
from letvic.models.trunk import BEVTrunk


class FlowGenerator(nn.Module):
    """``forward(canvas_t0, canvas_t1) -> latent flow``; ``decode(latent) -> (B, C, H, W)`` flow.

    Args:
        pillar_channels: channels of one pillar canvas (the input has twice as many).
        trunk: the trunk configuration (its own weights; ``fpn_channels`` = the map's C).
        compressor: the latent's shape (its own encoder / decoder).
    """

    def __init__(self, pillar_channels: int, trunk: TrunkConfig, compressor: CompressorConfig) -> None:
        super().__init__()
        self.trunk = BEVTrunk(trunk, 2 * pillar_channels)
        self.compressor = MapCompressor(trunk.fpn_channels, compressor, signed=True)

    def forward(self, canvas_t0: Tensor, canvas_t1: Tensor) -> Tensor:
        """(B, C_p, H_c, W_c) canvases of t0 and t1 -> (B, latent, h, w) latent flow."""
        return self.compressor.encode(self.trunk(torch.cat([canvas_t0, canvas_t1], 1))[0])

    def decode(self, latent: Tensor) -> Tensor:
        """(B, latent, h, w) -> (B, C, H, W) flow (map change per t1 - t0)."""
        return self.compressor.decode(latent)


def extrapolate(map_t1: Tensor, flow: Tensor, ratio: Tensor | float, renormalise: bool = True) -> Tensor:
    """``map_t1 + flow * ratio`` (B, C, H, W), rescaled per sample to the mean of ``map_t1``.

    Args:
        map_t1: (B, C, H, W) the infrastructure map at t1.
        flow: (B, C, H, W) its change per (t1 - t0).
        ratio: (t_target - t1) / (t1 - t0), a float or a (B,) tensor.
        renormalise: rescale to ``mean(map_t1) / mean(prediction)`` (factor detached).
    """
    r = torch.as_tensor(ratio, dtype=map_t1.dtype, device=map_t1.device).reshape(-1, 1, 1, 1)
    pred = map_t1 + flow * r
    if renormalise:
        dims = (1, 2, 3)
        scale = map_t1.mean(dims, keepdim=True) / pred.mean(dims, keepdim=True).clamp_min(1e-6)
        pred = pred * scale.detach()
    return pred


def flow_loss(predicted: Tensor, target: Tensor) -> Tensor:
    """Mean over the batch of ``(1 - cosine(flat predicted, flat target))**2``; ``target`` is detached."""
    cos = F.cosine_similarity(predicted.flatten(1), target.detach().flatten(1), dim=1)
    return ((1.0 - cos) ** 2).mean()
