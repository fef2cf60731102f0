"""Duplicate suppression by centre distance (class-wise, greedy by priority then score).

Two boxes of the same class are duplicates when their BEV centres are closer than
``radius_factor x sqrt(l x w)`` of the box kept first (half the object's size for ``radius_factor``
0.5: a car 4.5 x 1.9 m -> 1.46 m, a pedestrian 0.6 x 0.6 m -> 0.3 m) - CenterPoint's circle NMS with
a radius that follows the object's size instead of a table per class.

Used by the inference :class:`~letvic.models.lifecycle.Lifecycle` (a detect query is not born on top
of a live track or of a better birth; ``TrackingConfig.duplicate_radius``) and for the detection
output (:meth:`letvic.models.letvic.StepOutput.detections`). With undertrained models the detect
queries re-detect objects that are already tracked, and each duplicate is a false positive.
"""

from __future__ import annotations

import torch
from torch import Tensor


def suppress_duplicates(boxes: Tensor, labels: Tensor, scores: Tensor, radius_factor: float,
                        priority: Tensor | None = None, min_radius_m: float = 0.0) -> Tensor:
    """(N,) bool: the boxes kept.

    Args:
        boxes: (N, 9) box tensor (``cx, cy, cz, l, w, h, ...``, metres).
        labels: (N,) long classes; only boxes of one class suppress each other.
        scores: (N,) scores; higher first within a priority level.
        radius_factor: duplicate radius as a fraction of ``sqrt(l x w)`` of the kept box (<= 0: keep all).
        priority: (N,) bool, boxes that are considered before all others (e.g. live tracks), or None.
        min_radius_m: the radius is at least this (metres; with ``radius_factor`` > 0). A pedestrian's radius is
            0.3 m at a factor of 0.5.
    """
    n = boxes.shape[0]
    keep = torch.ones(n, dtype=torch.bool, device=boxes.device)
    if radius_factor <= 0 or n < 2:
        return keep
    key = scores.detach().float() + (2.0 * priority.float() if priority is not None else 0.0)  # scores in [0, 1]
    order = torch.argsort(key, descending=True)
    xy = boxes[order, :2].detach().float()
    size = (boxes[order, 3].clamp_min(0) * boxes[order, 4].clamp_min(0)).sqrt().detach().float()
    lab = labels[order]
    d = torch.cdist(xy, xy)  # (N, N) in sorted order
    same = lab[:, None] == lab[None, :]
    radius = (radius_factor * size).clamp_min(min_radius_m)
    close = same & (d < radius[:, None])  # row i suppresses column j when close to i
    close = close.cpu()
    alive = torch.ones(n, dtype=torch.bool)
    for i in range(n):
        if alive[i]:
            alive[i + 1:] &= ~close[i, i + 1:]
    keep[order] = alive.to(boxes.device)
    return keep
