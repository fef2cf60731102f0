"""Shared 2-D trunk: SECOND backbone + FPN neck with extra stride-2 levels (one set of weights for both sides).

SECOND: ``len(stage_channels)`` stages; stage ``i`` = Conv3x3(stride ``stage_strides[i]``) + BN + ReLU,
then ``stage_layers[i]`` x (Conv3x3 + BN + ReLU); convs without bias, BN eps 1e-3 / momentum
``bn_momentum`` (released: 0.01). FPN (mmdet's, not SECONDFPN): 1x1 lateral convs to ``fpn_channels``, top-down
nearest upsampling and addition, a 3x3 output conv per level, then ``extra_levels`` stride-2 3x3
convs on the last output ("on_output"). Paper preset: canvas 512^2 x 64 -> 4 levels of 256 channels at
256^2, 128^2, 64^2, 32^2 cells (SECOND 4.21 M + FPN 2.48 M parameters).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from letvic.models.config import TrunkConfig


def _conv_bn_relu(cin: int, cout: int, stride: int, momentum: float) -> list[nn.Module]:
    return [nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False),
            nn.BatchNorm2d(cout, eps=1e-3, momentum=momentum), nn.ReLU(inplace=True)]


class SECOND(nn.Module):
    """Canvas (B, C_in, H, W) -> one map per stage (B, stage_channels[i], H / prod(strides[:i+1]), ...)."""

    def __init__(self, cfg: TrunkConfig, in_channels: int) -> None:
        super().__init__()
        if not (len(cfg.stage_channels) == len(cfg.stage_strides) == len(cfg.stage_layers)):
            raise ValueError(f"TrunkConfig stage_channels / stage_strides / stage_layers must have one entry per "
                             f"stage, got {cfg.stage_channels}, {cfg.stage_strides}, {cfg.stage_layers}")
        stages = []
        cin = in_channels
        for cout, stride, layers in zip(cfg.stage_channels, cfg.stage_strides, cfg.stage_layers):
            mods = _conv_bn_relu(cin, cout, stride, cfg.bn_momentum)
            for _ in range(layers):
                mods += _conv_bn_relu(cout, cout, 1, cfg.bn_momentum)
            stages.append(nn.Sequential(*mods))
            cin = cout
        self.stages = nn.ModuleList(stages)

    def forward(self, x: Tensor) -> list[Tensor]:
        outs = []
        for stage in self.stages:
            x = stage(x)
            outs.append(x)
        return outs


class FPN(nn.Module):
    """Stage maps -> ``len(in_channels) + extra_levels`` maps of ``out_channels`` (finest first)."""

    def __init__(self, in_channels: tuple[int, ...], out_channels: int, extra_levels: int) -> None:
        super().__init__()
        self.lateral = nn.ModuleList(nn.Conv2d(c, out_channels, 1) for c in in_channels)
        self.output = nn.ModuleList(nn.Conv2d(out_channels, out_channels, 3, padding=1) for _ in in_channels)
        self.extra = nn.ModuleList(nn.Conv2d(out_channels, out_channels, 3, stride=2, padding=1)
                                   for _ in range(extra_levels))
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)

    def forward(self, feats: list[Tensor]) -> list[Tensor]:
        lat = [conv(f) for conv, f in zip(self.lateral, feats)]
        for i in range(len(lat) - 1, 0, -1):
            lat[i - 1] = lat[i - 1] + F.interpolate(lat[i], size=lat[i - 1].shape[-2:], mode="nearest")
        outs = [conv(x) for conv, x in zip(self.output, lat)]
        for conv in self.extra:
            outs.append(conv(outs[-1]))
        return outs


class BEVTrunk(nn.Module):
    """SECOND + FPN. forward(canvas (B, C_in, H, W)) -> ``cfg.num_levels`` maps (B, fpn_channels, H_l, W_l).

    On CPU the canvas is run channels-last (NHWC): oneDNN's convolutions then skip a layout reorder of
    every input and output (inference of the `small` trunk about 20 % faster on the 2-core benchmark
    host, ``benchmarks/profile_inference.py``), and the maps come out channels-last, which the BEV
    encoder flattens without a copy. Same values; callers must not assume a contiguous NCHW layout
    (use ``reshape``, not ``view``).
    """

    def __init__(self, cfg: TrunkConfig, in_channels: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.backbone = SECOND(cfg, in_channels)
        self.neck = FPN(cfg.stage_channels, cfg.fpn_channels, cfg.extra_levels)

    @property
    def num_levels(self) -> int:
        return self.cfg.num_levels

    def forward(self, canvas: Tensor) -> list[Tensor]:
        if canvas.device.type == "cpu":
            canvas = canvas.contiguous(memory_format=torch.channels_last)
        return self.neck(self.backbone(canvas))
