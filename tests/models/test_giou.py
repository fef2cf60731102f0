"""Bird's-eye-view GIoU along the GT's heading: known values, symmetry cases, gradients."""

import math

import torch

from letvic.models.giou import aligned_bev_giou, pairwise_bev_giou


def _box(x, y, l=4.0, w=2.0, yaw=0.0):
    return torch.tensor([x, y, -1.0, l, w, 1.5, yaw, 0.0, 0.0])


def test_identical_boxes_have_giou_one_at_any_heading():
    for yaw in (0.0, 0.7, math.pi / 4, 2.0):
        b = _box(3.0, -2.0, yaw=yaw)[None]
        torch.testing.assert_close(aligned_bev_giou(b, b), torch.ones(1))


def test_shift_along_the_gt_heading_gives_the_interval_iou():
    # GT 4 x 2 heading 90 deg (length along y); prediction shifted 1 m along y: overlap 3 x 2 = 6, union 10
    gt = _box(0.0, 0.0, yaw=math.pi / 2)[None]
    pred = _box(0.0, 1.0, yaw=0.0)[None]  # its own heading is ignored: laid along the GT's
    torch.testing.assert_close(aligned_bev_giou(pred, gt), torch.tensor([0.6]))
    # the same shift across the heading (x): overlap 4 x 1 = 4, union 12, hull 4 x 3 = 12
    torch.testing.assert_close(aligned_bev_giou(_box(1.0, 0.0)[None], gt), torch.tensor([4 / 12]))


def test_disjoint_boxes_are_negative_and_farther_is_worse():
    gt = _box(0.0, 0.0)[None]
    near, far = aligned_bev_giou(_box(5.0, 0.0)[None], gt), aligned_bev_giou(_box(9.0, 0.0)[None], gt)
    # near: hull 9 x 2 = 18, union 16 -> -2 / 18
    torch.testing.assert_close(near, torch.tensor([-2 / 18]))
    assert far < near < 0


def test_pairwise_shape_matches_elementwise_and_gradients_flow():
    pred = torch.stack([_box(0.2, 0.1), _box(5.0, 5.0, l=1.0, w=1.0)]).requires_grad_(True)
    gt = torch.stack([_box(0.0, 0.0), _box(5.0, 5.5, l=1.0, w=1.0), _box(-9.0, 2.0)])
    m = pairwise_bev_giou(pred, gt)
    assert m.shape == (2, 3)
    torch.testing.assert_close(m[1, 1], aligned_bev_giou(pred[1], gt[1]))
    (1 - m.diagonal()).sum().backward()
    assert pred.grad[:, [0, 1, 3, 4]].abs().sum() > 0 and pred.grad[:, 6].abs().sum() == 0
