"""Bird's-eye-view generalised IoU of a predicted box laid along its GT's heading (differentiable).

The matching cost and the IoU loss need an overlap measure that is cheap for every (query, GT) pair
and has gradients for the centre and the size. The exact rotated IoU
(:func:`letvic.models.query_interaction.bev_iou`) is neither. Here the predicted box is expressed in
the GT box's frame (its centre rotated by -yaw_gt) with its length along the GT's length axis - its own
heading is ignored (the L1 on sin / cos trains that) - so the two rectangles are axis-aligned in that
frame and the IoU and the enclosing box are closed-form. For a prediction with the GT's heading it is
the exact BEV IoU; GIoU (Rezatofighi et al. 2019) stays informative when the boxes do not overlap.
"""

from __future__ import annotations

import torch
from torch import Tensor


def aligned_bev_giou(pred: Tensor, gt: Tensor, eps: float = 1e-6) -> Tensor:
    """Element-wise GIoU in [-1, 1] of broadcastable box tensors ``pred (..., 9)`` and ``gt (..., 9)``.

    Box tensors are ``cx, cy, cz, l, w, h, yaw, vx, vy`` (metres, radians); only x, y, l, w of ``pred``
    and x, y, l, w, yaw of ``gt`` are used. ``pred (M, 9)`` with ``gt (M, 9)`` gives ``(M,)``;
    use :func:`pairwise_bev_giou` for every pair.
    """
    dx, dy = pred[..., 0] - gt[..., 0], pred[..., 1] - gt[..., 1]
    cos, sin = torch.cos(gt[..., 6]), torch.sin(gt[..., 6])
    u = cos * dx + sin * dy  # pred centre along the GT's length axis, metres
    v = -sin * dx + cos * dy  # ... along its width axis
    pl, pw = pred[..., 3].clamp_min(eps), pred[..., 4].clamp_min(eps)
    gl, gw = gt[..., 3].clamp_min(eps), gt[..., 4].clamp_min(eps)

    def overlap_and_hull(c: Tensor, a: Tensor, b: Tensor) -> tuple[Tensor, Tensor]:
        """1-D intervals [c - a/2, c + a/2] and [-b/2, b/2]: overlap length (>= 0) and hull length."""
        lo, hi = c - a / 2, c + a / 2
        inter = (torch.minimum(hi, b / 2) - torch.maximum(lo, -b / 2)).clamp_min(0)
        hull = torch.maximum(hi, b / 2) - torch.minimum(lo, -b / 2)
        return inter, hull

    iu, hu = overlap_and_hull(u, pl, gl)
    iv, hv = overlap_and_hull(v, pw, gw)
    inter = iu * iv
    union = pl * pw + gl * gw - inter
    hull = (hu * hv).clamp_min(eps)
    return inter / union - (hull - union) / hull


def pairwise_bev_giou(pred: Tensor, gt: Tensor) -> Tensor:
    """``pred (P, 9)``, ``gt (G, 9)`` -> ``(P, G)`` GIoU of every pair (see :func:`aligned_bev_giou`)."""
    return aligned_bev_giou(pred[:, None], gt[None])
