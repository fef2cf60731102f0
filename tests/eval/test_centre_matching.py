"""letvic.eval.centre_matching: greedy same-class centre matching, best score first."""

from __future__ import annotations

import numpy as np

from letvic.eval.centre_matching import match_centres


def test_best_score_first_nearest_same_class_within_the_radius():
    gt_xy = np.array([[0.0, 0.0], [3.0, 0.0], [10.0, 0.0]])
    gt_cls = np.array(["car", "car", "pedestrian"], dtype=object)
    xy = np.array([[0.5, 0.0], [0.2, 0.0], [10.0, 0.5], [3.0, 2.0], [20.0, 0.0]])
    cls = np.array(["car", "car", "car", "car", "car"], dtype=object)
    score = np.array([0.5, 0.9, 0.8, 0.7, 0.6])
    m = match_centres(xy, cls, score, gt_xy, gt_cls, radius=2.0)
    # box 1 (best score) takes GT 0; box 2 is the wrong class for GT 2; box 3 is exactly 2 m from GT 1 (inclusive)
    # and takes it; box 4 is beyond every GT; box 0 (lowest score) finds GT 0 and GT 1 taken
    assert m.tolist() == [-1, 0, -1, 1, -1]


def test_no_gt_or_no_boxes():
    none = np.zeros((0, 2))
    assert match_centres(np.ones((2, 2)), np.array(["car"] * 2, dtype=object), np.ones(2), none,
                         np.array([], dtype=object), 2.0).tolist() == [-1, -1]
    assert match_centres(none, np.array([], dtype=object), np.zeros(0), np.ones((1, 2)),
                         np.array(["car"], dtype=object), 2.0).tolist() == []
