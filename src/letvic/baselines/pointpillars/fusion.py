"""Intermediate fusion: infrastructure BEV features warped into the vehicle grid, then a fusion module.

The warp (:func:`warp_to_grid`) samples the source map at every destination cell centre mapped
through the 2-D affine part of the calibration (``x_src = R[:2, :2] x_dst + t[:2]`` of
``T_src_from_dst``; the gravity-aligned frames make the z terms negligible) with bilinear
``grid_sample`` (zeros outside the source range). It also returns the coverage mask (1 where the
destination cell centre falls inside the source grid).

:class:`BEVFusion` is the typed seam between the warp and the head: anything with
``forward(vehicle, infrastructure, coverage) -> fused`` fits (V2VNet / FFNet plug in here).
"""

from __future__ import annotations

from typing import Protocol

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from letvic.baselines.pointpillars.config import BEVFusionKind
from letvic.geometry.bev_grid import BEVGrid


def warp_to_grid(features: Tensor, src_grid: BEVGrid, dst_grid: BEVGrid,
                 T_src_from_dst: Tensor) -> tuple[Tensor, Tensor]:
    """Resample a BEV map of the source frame onto the destination grid.

    Args:
        features: (B, C, Hs, Ws) on ``src_grid`` (rows = y, cols = x).
        src_grid, dst_grid: metric grids of the source and destination frames.
        T_src_from_dst: (B, 4, 4) destination frame -> source frame.

    Returns:
        (B, C, Hd, Wd) warped features and (B, 1, Hd, Wd) coverage (1 inside the source grid, else 0).
    """
    b = features.shape[0]
    dev, dt = features.device, features.dtype
    xy = torch.as_tensor(dst_grid.cell_centres(), dtype=torch.float32, device=dev).reshape(-1, 2)  # (Hd*Wd, 2)
    T = T_src_from_dst.to(device=dev, dtype=torch.float32).reshape(b, 4, 4)
    src = xy[None] @ T[:, :2, :2].transpose(1, 2) + T[:, None, :2, 3]  # (B, Hd*Wd, 2)
    u = 2 * (src[..., 0] - src_grid.x_min) / src_grid.size_x - 1
    v = 2 * (src[..., 1] - src_grid.y_min) / src_grid.size_y - 1
    hd, wd = dst_grid.shape
    grid = torch.stack([u, v], -1).view(b, hd, wd, 2).to(dt)
    warped = F.grid_sample(features, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    coverage = ((u.abs() <= 1) & (v.abs() <= 1)).to(dt).view(b, 1, hd, wd)
    return warped, coverage


class BEVFusion(Protocol):
    """Fuses the vehicle map with the warped infrastructure map (None: no infrastructure this frame)."""

    def __call__(self, vehicle: Tensor, infrastructure: Tensor | None, coverage: Tensor | None) -> Tensor: ...


class ConcatFusion(nn.Module):
    """``[vehicle, infrastructure * coverage, coverage]`` -> 1x1 conv -> C channels.

    Initialised to the identity on the vehicle channels and small random weights (std 1e-2) on the
    rest, so training starts close to the vehicle-only detector while the infrastructure branch still
    gets gradients from the first step. A frame without infrastructure uses zeros for it (the same
    path, which then gives exactly the vehicle features at initialisation).
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.channels = channels
        self.conv = nn.Conv2d(2 * channels + 1, channels, 1)
        with torch.no_grad():
            nn.init.normal_(self.conv.weight, std=1e-2)
            self.conv.weight[:, :channels, 0, 0] = torch.eye(channels)
            self.conv.bias.zero_()

    def forward(self, vehicle: Tensor, infrastructure: Tensor | None, coverage: Tensor | None) -> Tensor:
        if infrastructure is None:
            infrastructure = torch.zeros_like(vehicle)
            coverage = vehicle.new_zeros(vehicle.shape[0], 1, *vehicle.shape[-2:])
        return self.conv(torch.cat([vehicle, infrastructure * coverage, coverage], dim=1))


class MaxFusion(nn.Module):
    """Element-wise maximum of the two maps where the infrastructure covers the cell (no parameters)."""

    def forward(self, vehicle: Tensor, infrastructure: Tensor | None, coverage: Tensor | None) -> Tensor:
        if infrastructure is None:
            return vehicle
        return torch.where(coverage > 0, torch.maximum(vehicle, infrastructure), vehicle)


def build_fusion(kind: BEVFusionKind, channels: int) -> nn.Module:
    """The fusion module of ``kind`` for maps of ``channels`` channels."""
    match kind:
        case BEVFusionKind.CONCAT:
            return ConcatFusion(channels)
        case BEVFusionKind.MAX:
            return MaxFusion()
    raise ValueError(f"unknown BEV fusion {kind!r}; expected one of {[k.value for k in BEVFusionKind]}")
