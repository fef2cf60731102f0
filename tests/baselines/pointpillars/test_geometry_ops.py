"""Rotated BEV IoU, the SECOND box residuals and the direction bins."""

import math

import numpy as np
import pytest
import shapely
import torch
from shapely.geometry import Polygon

from letvic.baselines.pointpillars.bev_iou import bev_corners, bev_iou
from letvic.baselines.pointpillars.box_coder import apply_direction, decode, direction_target, encode


def test_bev_iou_hand_cases():
    a = np.array([[0.0, 0.0, 2.0, 2.0, 0.0]])
    cases = {
        (0.0, 0.0, 2.0, 2.0, 0.0): 1.0,  # identical
        (0.0, 0.0, 2.0, 2.0, math.pi / 2): 1.0,  # a square turned by 90 degrees is the same square
        (1.0, 0.0, 2.0, 2.0, 0.0): 2.0 / 6.0,  # half overlap: 2 / (4 + 4 - 2)
        (5.0, 0.0, 2.0, 2.0, 0.0): 0.0,  # disjoint
        (0.0, 0.0, 1.0, 1.0, 0.3): 0.25,  # nested: 1 / 4
        (2.0, 0.0, 2.0, 2.0, 0.0): 0.0,  # touching edges
    }
    b = np.array(list(cases))
    np.testing.assert_allclose(bev_iou(a, b)[0], list(cases.values()), atol=1e-9)
    assert bev_iou(a, np.zeros((0, 5))).shape == (1, 0)


def test_bev_iou_matches_shapely_on_random_pairs():
    rng = np.random.default_rng(3)
    a = np.concatenate([rng.uniform(-3, 3, (20, 2)), rng.uniform(0.3, 5, (20, 2)), rng.uniform(-3, 3, (20, 1))], 1)
    b = np.concatenate([rng.uniform(-3, 3, (15, 2)), rng.uniform(0.3, 5, (15, 2)), rng.uniform(-3, 3, (15, 1))], 1)
    ours = bev_iou(a, b)
    ca, cb = bev_corners(a), bev_corners(b)
    ref = np.zeros_like(ours)
    for i in range(len(a)):
        for j in range(len(b)):
            pa, pb = Polygon(ca[i]), Polygon(cb[j])
            inter = shapely.intersection(pa, pb, grid_size=1e-12).area
            ref[i, j] = inter / (pa.area + pb.area - inter)
    np.testing.assert_allclose(ours, ref, atol=1e-6)
    assert (ours > 0).sum() > 20  # the random pairs do overlap


def test_residuals_round_trip_and_anchor_is_zero():
    rng = np.random.default_rng(0)
    anchors = torch.tensor(np.concatenate([rng.uniform(-40, 40, (50, 3)), rng.uniform(0.4, 5, (50, 3)),
                                           rng.choice([0.0, math.pi / 2], (50, 1))], 1), dtype=torch.float64)
    boxes = anchors.clone()
    boxes[:, :3] += torch.tensor(rng.normal(0, 1, (50, 3)))
    boxes[:, 3:6] *= torch.tensor(rng.uniform(0.5, 2, (50, 3)))
    boxes[:, 6] = torch.tensor(rng.uniform(-math.pi, math.pi, 50))
    deltas = encode(boxes, anchors)
    torch.testing.assert_close(decode(deltas, anchors), boxes)
    torch.testing.assert_close(encode(anchors, anchors), torch.zeros_like(anchors))
    # dx is normalised by the anchor's BEV diagonal
    a = torch.tensor([[0.0, 0.0, 0.0, 3.0, 4.0, 2.0, 0.0]])
    b = torch.tensor([[5.0, 0.0, 1.0, 3.0, 4.0, 2.0, 0.0]])
    torch.testing.assert_close(encode(b, a), torch.tensor([[1.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0]]))


@pytest.mark.parametrize("offset", [0.0, math.pi / 4])
def test_direction_bins_recover_the_half_turn(offset):
    yaw = torch.linspace(-math.pi + 1e-3, math.pi - 1e-3, 101, dtype=torch.float64)
    bins = direction_target(yaw, offset)
    assert set(bins.tolist()) == {0, 1}
    # the regression only knows the heading modulo pi: flip half of them by pi, the bins restore them
    ambiguous = yaw + math.pi * (torch.arange(101, dtype=torch.float64) % 2)
    restored = apply_direction(ambiguous, bins, offset)
    torch.testing.assert_close(torch.remainder(restored - yaw + math.pi, 2 * math.pi) - math.pi,
                               torch.zeros_like(yaw), atol=1e-9, rtol=0)
    assert restored.min() >= -math.pi and restored.max() < math.pi
