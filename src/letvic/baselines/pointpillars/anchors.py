"""Anchors on the head's feature grid and their assignment to ground truth by rotated BEV IoU.

Layout: at every head cell (row r = y, col c = x) there are ``A = classes x rotations`` anchors, class
major (class k, rotation j is slot ``k * R + j``), centred on the cell centre at the class's anchor
height. Flat anchor index ``((r * W + c) * A + slot)`` - the order the head's outputs are flattened in.
Each anchor belongs to one class and is scored by one logit (class-specific anchors).

Assignment (per class, anchors only meet GT of their own class), as in PointPillars / SECOND:

- an anchor whose best IoU with a GT is >= ``pos_iou`` of its class is positive for that GT;
- one whose best IoU is < ``neg_iou`` is negative; in between it is ignored;
- every GT also takes its best anchor (highest IoU; when no anchor overlaps it at all - small objects
  on a coarse grid - the anchor with the nearest centre, preferring the closer heading), so no
  object is left without a positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from letvic.baselines.pointpillars.bev_iou import bev_iou
from letvic.baselines.pointpillars.config import AnchorConfig
from letvic.geometry.bev_grid import BEVGrid


@dataclass
class Anchors:
    """The anchors of one side's head grid.

    Attributes:
        boxes: (N, 7) float32 ``x, y, z, l, w, h, yaw`` (metres, radians), N = H * W * A.
        labels: (N,) long class index of each anchor.
        grid: the head grid (H rows = y, W cols = x).
        per_location: A, anchors per cell.
    """

    boxes: Tensor
    labels: Tensor
    grid: BEVGrid
    per_location: int

    def __len__(self) -> int:
        return self.boxes.shape[0]


def make_anchors(grid: BEVGrid, cfg: AnchorConfig, z_centres: tuple[float, ...],
                 device: torch.device | str = "cpu") -> Anchors:
    """Anchors at every cell centre of ``grid``.

    Args:
        grid: the head's feature grid in the side's LiDAR frame.
        cfg: sizes and headings per class.
        z_centres: the anchor centre height per class in that frame (``cfg.z_vehicle`` or
            ``cfg.z_infrastructure``).
    """
    centres = torch.as_tensor(grid.cell_centres(), dtype=torch.float32)  # (H, W, 2)
    h, w = grid.shape
    rows = []
    for k in range(len(cfg.lengths)):
        for yaw in cfg.rotations:
            rows.append([z_centres[k], cfg.lengths[k], cfg.widths[k], cfg.heights[k], yaw, k])
    per = torch.tensor(rows, dtype=torch.float32)  # (A, 6): z, l, w, h, yaw, class
    a = per.shape[0]
    xy = centres[:, :, None, :].expand(h, w, a, 2)
    rest = per[None, None, :, :5].expand(h, w, a, 5)
    boxes = torch.cat([xy, rest], dim=-1).reshape(-1, 7)
    labels = per[:, 5].long().repeat(h * w)
    return Anchors(boxes.to(device), labels.to(device), grid, a)


@dataclass
class AnchorTargets:
    """Training targets of every anchor of one side.

    Attributes:
        labels: (N,) long: 1 positive, 0 negative, -1 ignored.
        matched_gt: (N,) long index of the GT a positive anchor regresses (-1 elsewhere).
        gt_boxes: (N, 7) the matched GT box of each anchor (zeros where not positive).
    """

    labels: Tensor
    matched_gt: Tensor
    gt_boxes: Tensor

    @property
    def positive(self) -> Tensor:
        return self.labels == 1

    @property
    def num_positive(self) -> int:
        return int(self.positive.sum())


def _bev(boxes: np.ndarray) -> np.ndarray:
    return boxes[:, [0, 1, 3, 4, 6]]


def assign_targets(anchors: Anchors, gt_boxes: Tensor, gt_labels: Tensor, cfg: AnchorConfig) -> AnchorTargets:
    """Assign anchors to GT (see the module docstring).

    Args:
        anchors: the side's anchors.
        gt_boxes: (G, >= 7) GT boxes ``x, y, z, l, w, h, yaw, ...`` in the same frame (extra columns,
            e.g. velocity, are ignored).
        gt_labels: (G,) long class indices.
        cfg: the per-class IoU thresholds.
    """
    n = len(anchors)
    device = anchors.boxes.device
    labels = np.zeros(n, dtype=np.int64)
    matched = np.full(n, -1, dtype=np.int64)
    a_np = anchors.boxes.detach().cpu().double().numpy()
    a_lab = anchors.labels.cpu().numpy()
    g_np = gt_boxes.detach().cpu().double().numpy().reshape(-1, gt_boxes.shape[-1] if gt_boxes.numel() else 7)[:, :7]
    g_lab = gt_labels.cpu().numpy().reshape(-1)
    for k in np.unique(g_lab):
        a_idx = np.flatnonzero(a_lab == k)
        g_idx = np.flatnonzero(g_lab == k)
        if a_idx.size == 0:
            continue
        iou = bev_iou(_bev(a_np[a_idx]), _bev(g_np[g_idx]))  # (Na, Gk)
        best_gt = iou.argmax(axis=1)
        best_iou = iou[np.arange(a_idx.size), best_gt]
        pos = best_iou >= cfg.pos_iou[k]
        ignore = (best_iou >= cfg.neg_iou[k]) & ~pos
        labels[a_idx[ignore]] = -1
        labels[a_idx[pos]] = 1
        matched[a_idx[pos]] = g_idx[best_gt[pos]]
        # every GT takes its best anchor
        for j, g in enumerate(g_idx):
            col = iou[:, j]
            if col.max() > 0:
                best = int(col.argmax())
            else:
                gap = np.hypot(a_np[a_idx, 0] - g_np[g, 0], a_np[a_idx, 1] - g_np[g, 1])
                turn = np.abs(np.sin(a_np[a_idx, 6] - g_np[g, 6]))
                best = int(np.argmin(gap + 1e-3 * turn))
            labels[a_idx[best]] = 1
            matched[a_idx[best]] = g
    gt_for_anchor = np.zeros((n, 7))
    pos_all = labels == 1
    gt_for_anchor[pos_all] = g_np[matched[pos_all]]
    return AnchorTargets(torch.as_tensor(labels, device=device), torch.as_tensor(matched, device=device),
                         torch.as_tensor(gt_for_anchor, dtype=torch.float32, device=device))
