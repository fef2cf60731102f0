"""Rotated NMS (per class) and the score-aware merge of late fusion on hand cases."""

import math

import numpy as np
import pytest

from letvic.baselines.pointpillars.nms import merge_detections, multiclass_nms, rotated_nms
from letvic.data.objects import Detections
from letvic.geometry.boxes import Boxes3D


def test_overlapping_boxes_are_suppressed_keeping_the_best():
    bev = np.array([[0.0, 0.0, 4.0, 2.0, 0.0], [0.3, 0.0, 4.0, 2.0, 0.05], [10.0, 0.0, 4.0, 2.0, 0.0]])
    keep = rotated_nms(bev, np.array([0.5, 0.9, 0.7]), iou_threshold=0.1)
    assert keep.tolist() == [1, 2]


def test_rotated_neighbours_that_do_not_overlap_are_kept():
    # two long thin boxes side by side, both turned by 45 degrees: their axis-aligned bounding boxes
    # overlap a lot, the rotated boxes do not touch
    d = 1.5 / math.sqrt(2)  # 1.5 m apart across their width (1 m)
    bev = np.array([[0.0, 0.0, 6.0, 1.0, math.pi / 4], [-d, d, 6.0, 1.0, math.pi / 4]])
    assert sorted(rotated_nms(bev, np.array([0.9, 0.8]), 0.01).tolist()) == [0, 1]
    # the same two boxes at 0 and 90 degrees cross each other: the weaker one goes
    crossing = np.array([[0.0, 0.0, 6.0, 1.0, 0.0], [0.0, 0.0, 6.0, 1.0, math.pi / 2]])
    assert rotated_nms(crossing, np.array([0.9, 0.8]), 0.01).tolist() == [0]


def test_classes_never_suppress_each_other():
    bev = np.array([[0.0, 0.0, 1.0, 1.0, 0.0]] * 3)
    keep = multiclass_nms(bev, np.array([0.4, 0.9, 0.6]), np.array([0, 1, 0]), 0.1)
    assert keep.tolist() == [1, 2]
    assert rotated_nms(np.zeros((0, 5)), np.zeros(0), 0.1).size == 0


def _dets(centres, scores, names, yaw=0.0):
    n = len(centres)
    return Detections(Boxes3D(np.asarray(centres, float), np.tile([4.0, 2.0, 1.5], (n, 1)), np.full(n, yaw)),
                      names, scores)


def test_late_fusion_merge_is_score_weighted():
    vehicle = _dets([[10.0, 0.0, -1.0], [30.0, 5.0, -1.0]], [0.6, 0.5], ["car", "car"])
    infra = _dets([[10.4, 0.0, -1.0], [50.0, 5.0, -1.0], [30.0, 5.0, -1.0]], [0.9, 0.7, 0.4],
                  ["car", "car", "pedestrian"], yaw=0.1)
    merged = merge_detections([vehicle, infra], iou_threshold=0.1)
    assert len(merged) == 4  # one object seen by both, one per side only, and a pedestrian
    assert merged.scores.tolist() == pytest.approx([0.9, 0.7, 0.5, 0.4])
    both = merged.select(np.array([0]))
    # centre: score-weighted mean (0.6 * 10 + 0.9 * 10.4) / 1.5 = 10.24; heading: the best member's
    assert both.boxes.center[0, 0] == pytest.approx(10.24)
    assert both.boxes.yaw[0] == pytest.approx(0.1)
    assert merged.class_names.tolist() == ["car", "car", "car", "pedestrian"]
    # a pedestrian on top of a car does not merge with it
    assert merged.boxes.center[3].tolist() == [30.0, 5.0, -1.0]


def test_merge_of_nothing_and_frame_check():
    assert len(merge_detections([Detections.empty(), Detections.empty()], 0.1)) == 0
    a = _dets([[0.0, 0.0, 0.0]], [0.5], ["car"])
    b = a.transform(np.eye(4), "world")
    with pytest.raises(ValueError, match="different frames"):
        merge_detections([a, b], 0.1)
