"""Pillar encoder of one side: torch voxelisation, the decorated 9-feature pillar net, scatter to a canvas.

One instance per agent role (vehicle, infrastructure), each with its own range and weights
(REFERENCE section 2). Everything is plain torch, differentiable from the pillar net on.

Voxelisation (per sweep): points outside ``point_cloud_range`` (max exclusive) are dropped; each
point falls in pillar ``(row, col) = (floor((y - y_min) / cell_y), floor((x - x_min) / cell_x))``.
At most ``max_points_per_pillar`` points are kept per pillar and at most ``max_pillars_train`` /
``max_pillars_test`` pillars per sweep (by ``self.training``):

- training: points are shuffled first (``generator`` if given, else torch's global RNG), so the kept
  points and, beyond the limit, the kept pillars are a random subset - deterministic given a
  seeded generator;
- evaluation: no randomness: the first points in input order are kept per pillar and, beyond the
  limit, the most populated pillars (ties: lowest cell index).

Decoration (9 features per point): x, y, z, intensity, offsets of x, y, z to the mean of the pillar's
kept points, offsets of x, y to the pillar centre. ``legacy_decoration`` reproduces mmdet3d's
quirk, which overwrites the absolute x, y with the centre offsets.

Pillar net: Linear(9, C, bias=False) -> BatchNorm1d -> ReLU -> max over the pillar's points. Unlike
mmdet3d's padded implementation, the batch-norm statistics and the max see only real points (no
zero-padding rows); the result does not depend on ``max_points_per_pillar`` padding.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from letvic.models.config import PillarConfig


@dataclass
class Pillars:
    """The kept points of a batch of sweeps, grouped into pillars.

    Attributes:
        points: (N, F) float, the kept points (x, y, z metres, intensity, ...).
        pillar_of_point: (N,) long, index into the pillar arrays.
        batch: (P,) long, sweep index of each pillar.
        row, col: (P,) long, canvas cell of each pillar (row = y, col = x).
    """

    points: Tensor
    pillar_of_point: Tensor
    batch: Tensor
    row: Tensor
    col: Tensor

    @property
    def num_pillars(self) -> int:
        return int(self.batch.shape[0])


class PillarEncoder(nn.Module):
    """Points of one side -> pillar-feature canvas (B, C, H, W) on ``cfg.grid`` (rows = y, cols = x)."""

    def __init__(self, cfg: PillarConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.grid = cfg.grid
        self.linear = nn.Linear(cfg.in_features + 5, cfg.out_channels, bias=False)
        self.norm = nn.BatchNorm1d(cfg.out_channels, eps=1e-3, momentum=cfg.bn_momentum)

    @property
    def max_pillars(self) -> int:
        return self.cfg.max_pillars_train if self.training else self.cfg.max_pillars_test

    def voxelize(self, points: list[Tensor], generator: torch.Generator | None = None) -> Pillars:
        """Group the points of each sweep into pillars (see the module docstring for the rules).

        Args:
            points: B tensors (N_b, >= in_features) float, in this side's LiDAR frame (metres);
                columns beyond ``in_features`` are ignored. N_b may be 0.
            generator: random source for the training-time subsampling.

        Returns:
            :class:`Pillars` of the whole batch (pillars of sweep 0 first).
        """
        g = self.grid
        nf = self.cfg.in_features
        device = self.linear.weight.device
        kept_points, kept_pid, batches, rows, cols = [], [], [], [], []
        offset = 0
        for b, pts in enumerate(points):
            if pts.dim() != 2 or pts.shape[1] < nf:
                raise ValueError(f"points[{b}] must be (N, >= {nf}), got shape {tuple(pts.shape)}")
            pts = pts[:, :nf].to(device=device, dtype=torch.float32)
            inside = ((pts[:, 0] >= g.x_min) & (pts[:, 0] < g.x_max) & (pts[:, 1] >= g.y_min)
                      & (pts[:, 1] < g.y_max) & (pts[:, 2] >= g.z_min) & (pts[:, 2] < g.z_max))
            pts = pts[inside]
            if self.training and pts.shape[0] > 1:
                perm = torch.randperm(pts.shape[0], generator=generator, device="cpu").to(device)
                pts = pts[perm]
            col = ((pts[:, 0] - g.x_min) / g.cell_x).floor().long().clamp_(0, g.width - 1)
            row = ((pts[:, 1] - g.y_min) / g.cell_y).floor().long().clamp_(0, g.height - 1)
            cell = row * g.width + col
            cell_sorted, order = torch.sort(cell, stable=True)
            uniq, counts = torch.unique_consecutive(cell_sorted, return_counts=True)
            group = torch.repeat_interleave(torch.arange(uniq.shape[0], device=device), counts)
            starts = torch.cumsum(counts, 0) - counts
            rank = torch.arange(cell_sorted.shape[0], device=device) - starts[group]
            keep_pt = rank < self.cfg.max_points_per_pillar
            if uniq.shape[0] > self.max_pillars:
                if self.training:
                    chosen = torch.randperm(uniq.shape[0], generator=generator, device="cpu").to(device)
                else:  # most populated first; stable sort keeps the lowest cell index among ties
                    chosen = torch.sort(-counts, stable=True).indices
                chosen = chosen[: self.max_pillars]
                keep_pillar = torch.zeros(uniq.shape[0], dtype=torch.bool, device=device)
                keep_pillar[chosen] = True
            else:
                keep_pillar = torch.ones(uniq.shape[0], dtype=torch.bool, device=device)
            new_index = torch.cumsum(keep_pillar.long(), 0) - 1  # old pillar -> new pillar (if kept)
            keep_pt &= keep_pillar[group]
            kept_points.append(pts[order[keep_pt]])
            kept_pid.append(new_index[group[keep_pt]] + offset)
            uniq = uniq[keep_pillar]
            batches.append(torch.full((uniq.shape[0],), b, dtype=torch.long, device=device))
            rows.append(uniq // g.width)
            cols.append(uniq % g.width)
            offset += uniq.shape[0]
        empty_l = torch.zeros(0, dtype=torch.long, device=device)
        return Pillars(
            points=torch.cat(kept_points) if kept_points else torch.zeros(0, nf, device=device),
            pillar_of_point=torch.cat(kept_pid) if kept_pid else empty_l,
            batch=torch.cat(batches) if batches else empty_l,
            row=torch.cat(rows) if rows else empty_l,
            col=torch.cat(cols) if cols else empty_l,
        )

    def decorate(self, pillars: Pillars) -> Tensor:
        """(N, in_features + 5) decorated point features (see the module docstring)."""
        g = self.grid
        pts, pid = pillars.points, pillars.pillar_of_point
        n_p = pillars.num_pillars
        sums = pts.new_zeros(n_p, 3).index_add_(0, pid, pts[:, :3])
        counts = pts.new_zeros(n_p).index_add_(0, pid, torch.ones_like(pts[:, 0]))
        mean = sums / counts.clamp(min=1).unsqueeze(1)
        to_mean = pts[:, :3] - mean[pid]
        centre_x = g.x_min + (pillars.col[pid].to(pts.dtype) + 0.5) * g.cell_x
        centre_y = g.y_min + (pillars.row[pid].to(pts.dtype) + 0.5) * g.cell_y
        to_centre = torch.stack([pts[:, 0] - centre_x, pts[:, 1] - centre_y], dim=1)
        raw = pts
        if self.cfg.legacy_decoration:
            raw = torch.cat([to_centre, pts[:, 2:]], dim=1)
        return torch.cat([raw, to_mean, to_centre], dim=1)

    def pillar_features(self, pillars: Pillars) -> Tensor:
        """(P, C) pillar features: Linear -> BatchNorm1d -> ReLU -> max over each pillar's points.

        Computed as ReLU(max(BN(Linear(x)))), the same value (ReLU is monotone) with the ReLU on P rows
        instead of N points; in eval mode the BatchNorm is folded into the Linear (one matmul).
        """
        c = self.cfg.out_channels
        if pillars.points.shape[0] == 0:
            return self.linear.weight.new_zeros(0, c)
        decorated = self.decorate(pillars)
        bn = self.norm
        if not bn.training:  # running statistics: fold them into the linear map
            scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
            x = F.linear(decorated, self.linear.weight * scale.unsqueeze(1), bn.bias - bn.running_mean * scale)
        elif decorated.shape[0] < 2:  # batch statistics undefined: use the running ones
            x = F.batch_norm(self.linear(decorated), bn.running_mean, bn.running_var, bn.weight, bn.bias,
                             training=False, eps=bn.eps)
        else:
            x = bn(self.linear(decorated))
        out = x.new_zeros(pillars.num_pillars, c)
        index = pillars.pillar_of_point.unsqueeze(1).expand(-1, c)
        return F.relu(out.scatter_reduce(0, index, x, reduce="amax", include_self=False))

    def forward(self, points: list[Tensor], generator: torch.Generator | None = None) -> Tensor:
        """Points of B sweeps -> (B, C, H, W) canvas on ``cfg.grid``; empty pillars are zero.

        On CPU the canvas is channels-last in memory (it is built as (B, H, W, C); see
        :class:`letvic.models.trunk.BEVTrunk`), elsewhere contiguous NCHW.

        Args:
            points: B tensors (N_b, >= 4): x, y, z (metres, this side's LiDAR frame), intensity.
            generator: random source for the training-time subsampling.
        """
        g = self.grid
        pillars = self.voxelize(points, generator)
        feats = self.pillar_features(pillars)  # (P, C)
        c = self.cfg.out_channels
        canvas = feats.new_zeros(len(points) * g.height * g.width, c)
        flat = (pillars.batch * g.height + pillars.row) * g.width + pillars.col
        canvas = canvas.index_put((flat,), feats)
        layout = torch.channels_last if canvas.device.type == "cpu" else torch.contiguous_format
        return canvas.view(len(points), g.height, g.width, c).permute(0, 3, 1, 2).contiguous(memory_format=layout)
