"""The frame-wise training forward of PointPillars (the counterpart of the engine's ``ClipForward``).

A clip is a run of frames; PointPillars has no temporal state, so the clip loss is the sum of its
frames' losses (clips of length 1 are the usual case). This module is what DDP wraps.
"""

from __future__ import annotations

import torch
from torch import nn

from letvic.baselines.pointpillars.detector import PointPillars
from letvic.data.structures import Clip


class FrameForward(nn.Module):
    """``forward(clip) -> (loss, stats)``: the sum of the frame losses of the clip."""

    def __init__(self, model: PointPillars) -> None:
        super().__init__()
        self.model = model

    def forward(self, clip: Clip) -> tuple[torch.Tensor, dict[str, float]]:
        total = None
        for frame in clip.frames:
            part = self.model.loss(frame)
            total = part if total is None else total + part
        stats = {"loss_cls": float(total.cls.detach()), "loss_box": float(total.box.detach()),
                 "loss_dir": float(total.dir.detach()), "num_gt": float(total.num_gt),
                 "num_positive": float(total.num_positive)}
        return total.total, stats
