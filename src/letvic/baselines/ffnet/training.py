"""FFNet's stage-2 training forward: the feature-flow generator learns, self-supervised, to predict
the infrastructure map of a later sweep (the release's ``flow_training``).

A clip of consecutive cooperative frames gives consecutive infrastructure sweeps t0, t1 and t2 =
t1 + 1 .. (length - 2) frames (drawn uniformly, the release's ``t2 = t1 + U{1, 2}`` with clips of 4).
The frozen infrastructure encoder and compressor give F(t1) and the target F(t2) (no gradients);
the flow generator reads the canvases of t0 and t1; the loss is
:func:`~letvic.baselines.ffnet.flow.flow_loss` of ``extrapolate(F(t1), flow, (t2 - t1) / (t1 - t0))``
against F(t2). No labels are read. A clip without three increasing infrastructure sweeps gives a
zero loss (counted in the stats as ``skipped``). Stage 1 trains with the PointPillars frame-wise
forward (:class:`letvic.baselines.pointpillars.training.FrameForward`: ``FFNet.loss``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from letvic.baselines.ffnet.detector import FFNet
from letvic.baselines.ffnet.flow import extrapolate, flow_loss
from letvic.data.structures import Clip


class FlowForward(nn.Module):
    """``forward(clip) -> (loss, stats)`` of stage FLOW (see the module docstring)."""

    def __init__(self, model: FFNet) -> None:
        super().__init__()
        self.model = model

    def forward(self, clip: Clip) -> tuple[torch.Tensor, dict[str, float]]:
        model = self.model
        sweeps = [f.infrastructure for f in clip.frames]
        zero = sum(p.sum() for p in model.flow.parameters()) * 0.0
        if len(sweeps) < 3 or any(s is None for s in sweeps) or any(
                b.timestamp <= a.timestamp for a, b in zip(sweeps, sweeps[1:])):
            return zero, {"loss_flow": 0.0, "skipped": 1.0}
        j2 = 2 if len(sweeps) == 3 else int(torch.randint(2, len(sweeps), ()))
        s0, s1, s2 = sweeps[0], sweeps[1], sweeps[j2]
        with torch.no_grad():
            canvases = [model.infrastructure.canvas(torch.as_tensor(s.points, device=model.device)) for s in (s0, s1, s2)]
            maps = model.infrastructure_map(torch.cat([canvases[1], canvases[2]]))
            map_t1, map_t2 = maps[:1], maps[1:]
        flow = model.flow.decode(model.flow(canvases[0], canvases[1]))
        ratio = (s2.timestamp - s1.timestamp) / (s1.timestamp - s0.timestamp)
        predicted = extrapolate(map_t1, flow, ratio)
        loss = flow_loss(predicted, map_t2)
        with torch.no_grad():
            stale = F.cosine_similarity(map_t1.flatten(1), map_t2.flatten(1), dim=1).mean()
            pred = F.cosine_similarity(predicted.flatten(1), map_t2.flatten(1), dim=1).mean()
        return loss, {"loss_flow": float(loss.detach()), "cos_predicted": float(pred), "cos_stale": float(stale),
                      "skipped": 0.0}
