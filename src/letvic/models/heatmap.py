"""BEV centre heatmap: detect queries initialised from the BEV instead of a learned table.

An option of the decoder (``DecoderConfig.query_init = QueryInit.BEV_HEATMAP``), not the paper's
design: LET-VIC (like UniAD) starts its detect queries from a learned embedding table, and DETR-style
learned queries are known to need long schedules. For CPU budgets the ``small`` preset instead
follows the query initialisation of TransFusion (Bai et al. 2022) / CenterPoint (Yin et al. 2021):

1. a per-cell classification head on the fused BEV ``(1, H * W, C) -> (H * W, K)`` centre logits,
   trained with CenterNet's Gaussian focal loss against a Gaussian per GT centre (:func:`heatmap_targets`,
   :func:`gaussian_focal_loss`);
2. the ``Q`` highest local maxima (3 x 3) of the class-max probability become the detect queries:
   reference = the cell centre (normalised x, y; z at mid-height), content = the BEV feature of the
   cell + an embedding of the cell's best class, position embedding = an MLP of the normalised (x, y);
3. optionally (``DecoderConfig.heatmap_offset``) a per-cell regression of the sub-cell centre offset
   (CenterPoint's "reg" head; in cells, densely supervised at each GT's cell, :func:`offset_targets`):
   the query's reference is then its cell centre + that offset (detached: the dense L1 teaches it).

Track queries are untouched; the decoder, the matcher and the lifecycle see the same N = T + Q queries.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from letvic.geometry.bev_grid import BEVGrid
from letvic.models.heads import PRIOR_PROB


@dataclass
class HeatmapQueries:
    """Detect queries chosen from the heatmap.

    Attributes:
        content, pos: (1, Q, C) query content and position embedding.
        reference: (1, Q, 3) normalised references (cell centres, z = 0.5).
        logits: (H * W, K) the heatmap logits (for the loss).
        cells: (Q,) long row-major cell index of each query.
        offsets: (H * W, 2) predicted sub-cell centre offsets (x, y) in cells, relative to the cell
            centre, when the head regresses them (else None).
    """

    content: Tensor
    pos: Tensor
    reference: Tensor
    logits: Tensor
    cells: Tensor
    offsets: Tensor | None = None

    def query_probabilities(self) -> Tensor:
        """(Q, K) heatmap probabilities at each query's cell (no gradient)."""
        return torch.sigmoid(self.logits[self.cells].detach().float())


class BEVHeatmapQueries(nn.Module):
    """Heatmap head + top-Q query selection on a BEV of shape (H, W) (rows = y, cols = x).

    Args:
        embed_dims: C. num_classes: K. num_queries: Q (at most H * W are available).
        offset: also regress each cell's sub-cell centre offset (a zero-initialised head, so queries
            start at cell centres).
    """

    def __init__(self, embed_dims: int, num_classes: int, num_queries: int, offset: bool = False) -> None:
        super().__init__()
        self.num_queries = num_queries
        self.head = nn.Sequential(nn.Linear(embed_dims, embed_dims), nn.ReLU(inplace=True),
                                  nn.Linear(embed_dims, num_classes))
        nn.init.constant_(self.head[-1].bias, -math.log((1.0 - PRIOR_PROB) / PRIOR_PROB))
        self.offset_head = None
        if offset:
            self.offset_head = nn.Sequential(nn.Linear(embed_dims, embed_dims), nn.ReLU(inplace=True),
                                             nn.Linear(embed_dims, 2))
            nn.init.zeros_(self.offset_head[-1].weight)
            nn.init.zeros_(self.offset_head[-1].bias)
        self.class_embedding = nn.Embedding(num_classes, embed_dims)
        self.pos_mlp = nn.Sequential(nn.Linear(2, embed_dims), nn.ReLU(inplace=True), nn.Linear(embed_dims, embed_dims))

    def forward(self, bev: Tensor, bev_shape: tuple[int, int]) -> HeatmapQueries:
        """bev: (1, H * W, C) -> :class:`HeatmapQueries` with Q = min(num_queries, H * W)."""
        h, w = bev_shape
        logits = self.head(bev[0])  # (H*W, K)
        with torch.no_grad():
            prob = torch.sigmoid(logits.float()).max(-1).values.view(1, 1, h, w)
            peak = prob == F.max_pool2d(prob, 3, stride=1, padding=1)
            score = torch.where(peak, prob, prob - 1.0).flatten()  # local maxima first, then the rest
            cells = score.topk(min(self.num_queries, h * w)).indices
            label = logits[cells].argmax(-1)
        row, col = cells // w, cells % w
        centre = torch.stack([col.to(bev.dtype) + 0.5, row.to(bev.dtype) + 0.5], -1)  # (Q, 2) cells
        offsets = None
        if self.offset_head is not None:
            offsets = self.offset_head(bev[0])  # (H*W, 2)
            centre = centre + offsets[cells].detach().to(centre.dtype)
        size = centre.new_tensor([w, h])
        ref_xy = (centre / size).clamp(0.0, 1.0)
        reference = torch.cat([ref_xy, ref_xy.new_full((ref_xy.shape[0], 1), 0.5)], -1)[None]
        content = (bev[0, cells] + self.class_embedding(label))[None]
        pos = self.pos_mlp(ref_xy)[None]
        return HeatmapQueries(content, pos, reference, logits, cells, offsets)


def heatmap_targets(boxes: Tensor, labels: Tensor, grid: BEVGrid, bev_shape: tuple[int, int], num_classes: int,
                    min_radius: float = 2.0, overlap: float = 0.1) -> Tensor:
    """Gaussian centre targets (H * W, K) in [0, 1]; exactly 1 at the cell holding each GT centre.

    Args:
        boxes: (G, 9) GT box tensor in the BEV's frame (metres). labels: (G,) class indices.
        grid: the BEV grid (rows = y, cols = x). bev_shape: (H, W).
        min_radius: smallest Gaussian radius in cells; sigma = (2 r + 1) / 6 (CenterNet).
        overlap: the CenterNet radius rule's minimum IoU of a box shifted by the radius.

    GT centres outside the grid contribute nothing.
    """
    h, w = bev_shape
    target = boxes.new_zeros(h * w, num_classes)
    if boxes.shape[0] == 0:
        return target
    cell_x, cell_y = grid.size_x / w, grid.size_y / h
    cx, cy, inside = _centre_cells(boxes, grid, bev_shape)
    if not bool(inside.any()):
        return target
    cx, cy, labels = cx[inside].floor(), cy[inside].floor(), labels[inside]
    radius = gaussian_radius(boxes[inside, 3] / cell_x, boxes[inside, 4] / cell_y, overlap).clamp_min(min_radius)
    sigma = (2.0 * radius + 1.0) / 6.0
    rows = torch.arange(h, device=boxes.device, dtype=boxes.dtype)
    cols = torch.arange(w, device=boxes.device, dtype=boxes.dtype)
    d2 = (cols[None, None, :] - cx[:, None, None]) ** 2 + (rows[None, :, None] - cy[:, None, None]) ** 2
    g = torch.exp(-d2 / (2.0 * sigma[:, None, None] ** 2)).flatten(1)  # (G, H*W)
    for k in labels.unique().tolist():
        target[:, k] = g[labels == k].max(0).values
    return target


def _centre_cells(boxes: Tensor, grid: BEVGrid, bev_shape: tuple[int, int]) -> tuple[Tensor, Tensor, Tensor]:
    """GT centres in (fractional) cell units ``cx, cy (G,)`` and the mask of those inside the grid."""
    h, w = bev_shape
    cx = (boxes[:, 0] - grid.x_min) / (grid.size_x / w)
    cy = (boxes[:, 1] - grid.y_min) / (grid.size_y / h)
    inside = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h)
    return cx, cy, inside


def offset_targets(boxes: Tensor, grid: BEVGrid, bev_shape: tuple[int, int]) -> tuple[Tensor, Tensor]:
    """Sub-cell centre offsets of the GT: ``cells (G',)`` row-major index of the cell holding each centre
    inside the grid and ``offsets (G', 2)`` = centre - cell centre in cells (x, y), each in [-0.5, 0.5).

    Args:
        boxes: (G, 9) GT box tensor in the BEV's frame (metres). grid, bev_shape: the BEV grid, (H, W).
    """
    w = bev_shape[1]
    cx, cy, inside = _centre_cells(boxes, grid, bev_shape)
    cx, cy = cx[inside], cy[inside]
    col, row = cx.floor(), cy.floor()
    cells = (row * w + col).long()
    return cells, torch.stack([cx - col - 0.5, cy - row - 0.5], -1)


def offset_loss(offsets: Tensor, boxes: Tensor, grid: BEVGrid, bev_shape: tuple[int, int]) -> Tensor:
    """Summed L1 (cells) of the predicted offsets ``(H * W, 2)`` at the GT cells (the caller normalises)."""
    cells, target = offset_targets(boxes, grid, bev_shape)
    return (offsets[cells].float() - target).abs().sum()


def gaussian_radius(length: Tensor, width: Tensor, overlap: float) -> Tensor:
    """CenterNet's radius (in cells) for boxes of ``length`` x ``width`` cells: the smallest of the three
    corner-shift cases that keeps IoU >= ``overlap``."""
    a1, b1, c1 = 1.0, length + width, width * length * (1 - overlap) / (1 + overlap)
    r1 = (b1 + torch.sqrt(b1 ** 2 - 4 * a1 * c1)) / 2
    a2, b2, c2 = 4.0, 2 * (length + width), (1 - overlap) * width * length
    r2 = (b2 + torch.sqrt(b2 ** 2 - 4 * a2 * c2)) / 2
    a3, b3, c3 = 4 * overlap, -2 * overlap * (length + width), (overlap - 1) * width * length
    r3 = (b3 + torch.sqrt(b3 ** 2 - 4 * a3 * c3)) / 2
    return torch.minimum(torch.minimum(r1, r2), r3)


def gaussian_focal_loss(logits: Tensor, target: Tensor, alpha: float = 2.0, gamma: float = 4.0) -> Tensor:
    """CenterNet's penalty-reduced focal loss, summed (the caller normalises by the number of GT).

    logits, target: (H * W, K); a cell is positive where ``target == 1``.
    """
    p = torch.sigmoid(logits.float()).clamp(1e-4, 1 - 1e-4)
    pos = target.eq(1.0)
    pos_loss = -torch.log(p) * (1 - p) ** alpha * pos
    neg_loss = -torch.log(1 - p) * p ** alpha * (1 - target) ** gamma * ~pos
    return pos_loss.sum() + neg_loss.sum()
