"""A tiny PointPillars detector overfits one fixture frame: it finds the ground-truth cars afterwards."""

from pathlib import Path

import numpy as np
import pytest
import torch

from letvic.baselines.pointpillars import FusionMode, PointPillars, preset
from letvic.data.spd_reader import SPDDataset

FIXTURE = Path(__file__).resolve().parents[2] / "fixtures" / "spd_mini"


def car_recall(model: PointPillars, frame, min_score: float = 0.3, max_distance: float = 2.0) -> float:
    """Share of the GT cars inside the vehicle range with a detected car within ``max_distance`` metres."""
    gt = model.prepare(frame).gt
    cars = gt.boxes[gt.labels == model.classes.index("car")].numpy()
    dets = model.detect(frame)
    found = dets.select((dets.class_names == "car") & (dets.scores >= min_score)).boxes.center[:, :2]
    if len(found) == 0:
        return 0.0
    gaps = np.hypot(found[None, :, 0] - cars[:, None, 0], found[None, :, 1] - cars[:, None, 1])
    return float((gaps.min(axis=1) <= max_distance).mean())


@pytest.mark.slow
@pytest.mark.parametrize("fusion", [FusionMode.EARLY, FusionMode.LATE])
def test_tiny_detector_overfits_one_frame(fusion):
    frame = SPDDataset(FIXTURE, split="val")[0]  # two cars in the vehicle range
    torch.manual_seed(0)
    model = PointPillars(preset("tiny", fusion))
    for m in model.modules():  # the released BN momentum (0.01) would leave the running statistics behind
        if isinstance(m, (torch.nn.BatchNorm1d, torch.nn.BatchNorm2d)):
            m.momentum = 0.1
    model.eval()
    assert car_recall(model, frame) == 0.0  # untrained: nothing above the score
    optimizer = torch.optim.AdamW(model.parameters(), lr=3e-3)
    first = None
    for _ in range(150):
        model.train()
        loss = model.loss(frame)
        first = first if first is not None else float(loss.total.detach())
        optimizer.zero_grad()
        loss.total.backward()
        optimizer.step()
    assert float(loss.total.detach()) < 0.1 * first
    model.eval()
    assert car_recall(model, frame) > 0.5
