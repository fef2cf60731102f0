"""The codec's confidence-sparse cell selection (in the spirit of Where2comm): a cell is sent when the
infrastructure side's foreground confidence reaches the threshold; cells not sent decode from a zero code.

In training the gate is ``hard + conf - conf.detach()`` (a straight-through estimator: forward the 0/1 mask,
backward the confidence), so the model's loss and the codec's rate term train the confidence head.
"""

from __future__ import annotations

import torch
from torch import Tensor


def select_cells(confidence: Tensor, threshold: float) -> Tensor:
    """(H, W) confidence -> (H, W) bool mask of the cells sent (every cell when ``threshold`` is 0)."""
    if threshold <= 0:
        return torch.ones_like(confidence, dtype=torch.bool)
    return confidence >= threshold


def gate(code: Tensor, confidence: Tensor, mask: Tensor) -> Tensor:
    """``code`` (1, k, H, W) with the cells outside ``mask`` (H, W) zeroed; the gradient reaches
    ``confidence`` (H, W) through the straight-through gate."""
    hard = mask.to(code.dtype)
    return code * (hard + confidence - confidence.detach())[None, None]
