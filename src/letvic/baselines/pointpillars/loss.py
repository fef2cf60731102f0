"""PointPillars' training losses of one side: focal classification, smooth-L1 box residuals with the
sin-difference on yaw, and the direction cross-entropy - all normalised by the number of positive anchors.

- classification: sigmoid focal loss (alpha, gamma) over positive and negative anchors (ignored
  anchors do not count), target 1 for positives;
- box: smooth-L1 (beta) of the 7 residuals of positive anchors, the yaw entry compared as
  ``sin(yaw_pred - yaw_gt)`` (written as ``sin(p) cos(t)`` vs ``cos(p) sin(t)``), so a box turned by
  pi costs nothing - the direction classifier decides that half-turn;
- direction: cross-entropy of the 2 bins of positive anchors.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from letvic.baselines.pointpillars.anchors import Anchors, AnchorTargets
from letvic.baselines.pointpillars.box_coder import direction_target, encode
from letvic.baselines.pointpillars.config import DetectionLossConfig
from letvic.baselines.pointpillars.head import HeadOutput
from letvic.models.criterion import sigmoid_focal_loss


@dataclass
class DetectionLoss:
    """Weighted loss terms of one or more sides (scalars) and the positives they were normalised by."""

    cls: Tensor
    box: Tensor
    dir: Tensor
    num_positive: int
    num_gt: int

    @property
    def total(self) -> Tensor:
        return self.cls + self.box + self.dir

    def __add__(self, other: DetectionLoss) -> DetectionLoss:
        return DetectionLoss(self.cls + other.cls, self.box + other.box, self.dir + other.dir,
                             self.num_positive + other.num_positive, self.num_gt + other.num_gt)


def side_loss(out: HeadOutput, anchors: Anchors, targets: AnchorTargets, cfg: DetectionLossConfig,
              num_gt: int) -> DetectionLoss:
    """The loss of one side (batch of one map): ``out`` fields (1, N, ...) against ``targets`` of N anchors."""
    logits, deltas, dir_logits = out.cls_logits[0], out.box_deltas[0], out.dir_logits[0]
    pos = targets.positive
    cared = targets.labels >= 0
    norm = max(1, targets.num_positive)
    cls = sigmoid_focal_loss(logits[cared], pos[cared].to(logits.dtype), cfg.focal_gamma, cfg.focal_alpha).sum() / norm
    if targets.num_positive:
        gt = targets.gt_boxes[pos]
        target = encode(gt, anchors.boxes[pos])
        pred = deltas[pos]
        # sin-difference on yaw: sin(p - t) = sin(p) cos(t) - cos(p) sin(t)
        pred = torch.cat([pred[:, :6], (torch.sin(pred[:, 6]) * torch.cos(target[:, 6]))[:, None]], 1)
        target = torch.cat([target[:, :6], (torch.cos(deltas[pos][:, 6]) * torch.sin(target[:, 6]))[:, None]], 1)
        weights = torch.as_tensor(cfg.code_weights, dtype=pred.dtype, device=pred.device)
        box = (F.smooth_l1_loss(pred, target, beta=cfg.smooth_l1_beta, reduction="none") * weights).sum() / norm
        direction = F.cross_entropy(dir_logits[pos], direction_target(gt[:, 6], cfg.dir_offset),
                                    reduction="sum") / norm
    else:
        box = direction = deltas.sum() * 0.0 + dir_logits.sum() * 0.0
    return DetectionLoss(cfg.cls_weight * cls, cfg.box_weight * box, cfg.dir_weight * direction,
                         targets.num_positive, num_gt)
