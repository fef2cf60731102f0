"""Anchor generation on the head grid and assignment to ground truth by rotated BEV IoU."""

import math

import torch

from letvic.baselines.pointpillars.anchors import assign_targets, make_anchors
from letvic.baselines.pointpillars.config import AnchorConfig
from letvic.geometry.bev_grid import BEVGrid

CFG = AnchorConfig(lengths=(4.0, 0.6), widths=(2.0, 0.6), heights=(1.5, 1.7), z_vehicle=(-1.0, -0.9),
                   z_infrastructure=(-1.2, -1.1), pos_iou=(0.6, 0.5), neg_iou=(0.45, 0.35))
GRID = BEVGrid(0.0, 0.0, -3.0, 8.0, 4.0, 1.0, 2.0, 2.0)  # 2 rows x 4 cols of 2 m


def test_layout_row_col_class_rotation():
    a = make_anchors(GRID, CFG, CFG.z_vehicle)
    assert a.per_location == 4 and len(a) == 2 * 4 * 4
    boxes = a.boxes.view(2, 4, 4, 7)
    # (row 1, col 2) is centred at x = 5, y = 3
    torch.testing.assert_close(boxes[1, 2, :, :2], torch.tensor([[5.0, 3.0]] * 4))
    # slots: class-major, then rotation 0, pi/2
    assert a.labels.view(2, 4, 4)[0, 0].tolist() == [0, 0, 1, 1]
    torch.testing.assert_close(boxes[0, 0, :, 6], torch.tensor([0.0, math.pi / 2, 0.0, math.pi / 2]))
    torch.testing.assert_close(boxes[0, 0, 0, 2:6], torch.tensor([-1.0, 4.0, 2.0, 1.5]))
    torch.testing.assert_close(boxes[0, 0, 2, 2:6], torch.tensor([-0.9, 0.6, 0.6, 1.7]))


def _index(row, col, slot):
    return (row * 4 + col) * 4 + slot


def test_assignment_positive_negative_ignored():
    a = make_anchors(GRID, CFG, CFG.z_vehicle)
    # a car exactly on the anchor (row 0, col 1, heading 0) and a pedestrian right on (row 1, col 3)
    gt = torch.tensor([[3.0, 1.0, -1.0, 4.0, 2.0, 1.5, 0.0], [7.0, 3.0, -0.9, 0.6, 0.6, 1.7, 0.0]])
    t = assign_targets(a, gt, torch.tensor([0, 1]), CFG)
    pos = set(torch.nonzero(t.labels == 1).squeeze(1).tolist())
    # car: its own anchor (IoU 1); the 90-degree anchor at the same cell overlaps 4 / 12 -> negative (< 0.45);
    # the neighbouring 0-degree anchors (shifted 2 m along x) overlap 4 / 12 too
    assert _index(0, 1, 0) in pos and _index(1, 3, 2) in pos and _index(1, 3, 3) in pos  # a square: both headings
    assert len(pos) == 3
    assert t.labels[_index(0, 1, 1)] == 0 and t.labels[_index(0, 0, 0)] == 0
    assert t.matched_gt[_index(0, 1, 0)] == 0 and t.matched_gt[_index(1, 3, 2)] == 1
    torch.testing.assert_close(t.gt_boxes[_index(0, 1, 0)], gt[0])
    # pedestrian anchors never match the car and car anchors never match the pedestrian
    assert (t.matched_gt[a.labels == 0] != 1).all() and (t.matched_gt[a.labels == 1] != 0).all()


def test_between_thresholds_is_ignored():
    a = make_anchors(GRID, CFG, CFG.z_vehicle)
    # a car at x = 4.2 between the anchors at x = 3 and x = 5 (4 m x 2 m, heading 0):
    # 0.8 m from x = 5: IoU 3.2 * 2 / (16 - 6.4) = 0.67 >= 0.6 -> positive;
    # 1.2 m from x = 3: IoU 2.8 * 2 / (16 - 5.6) = 0.54, between 0.45 and 0.6 -> ignored
    gt = torch.tensor([[4.2, 1.0, -1.0, 4.0, 2.0, 1.5, 0.0]])
    t = assign_targets(a, gt, torch.tensor([0]), CFG)
    assert t.labels[_index(0, 2, 0)] == 1  # centre 5.0: 0.8 m away, IoU 0.67
    assert t.labels[_index(0, 1, 0)] == -1  # centre 3.0: 1.2 m away, IoU 0.54: ignored
    assert t.num_positive == 1


def test_every_gt_gets_an_anchor_even_without_overlap():
    coarse = BEVGrid(0.0, 0.0, -3.0, 16.0, 16.0, 1.0, 4.0, 4.0)  # pedestrians fall between anchors
    a = make_anchors(coarse, CFG, CFG.z_vehicle)
    gt = torch.tensor([[4.0, 4.0, -0.9, 0.6, 0.6, 1.7, 0.0]])  # on a cell corner: no anchor overlaps it
    t = assign_targets(a, gt, torch.tensor([1]), CFG)
    assert t.num_positive == 1
    best = int(torch.nonzero(t.labels == 1))
    assert a.labels[best] == 1 and torch.dist(a.boxes[best, :2], gt[0, :2]) < 2.9


def test_no_ground_truth_means_all_negative():
    a = make_anchors(GRID, CFG, CFG.z_vehicle)
    t = assign_targets(a, torch.zeros(0, 9), torch.zeros(0, dtype=torch.long), CFG)
    assert (t.labels == 0).all() and t.num_positive == 0
