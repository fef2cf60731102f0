"""Detection metrics through the devkit: a hand-computed AP, perfect detections, ranges, empty files."""

import numpy as np
import pytest

from letvic.errors import DataFormatError
from letvic.eval.ground_truth import build_ground_truth
from letvic.eval.metrics import evaluate_detection
from letvic.eval.results import Results, ResultKind, results_from_predictions


def test_hand_computed_ap(scenes):
    """3 GT cars; predictions by score: TP (0.9), FP (0.8), TP (0.7), TP (0.6).

    Operating points (recall, precision): (1/3, 1), (1/3, 1/2), (2/3, 2/3), (1, 3/4); the curve
    between them is what the devkit interpolates on (after the FP, from (1/3, 1/2)).
    """
    scene = scenes.Scene("0001", 1, [
        scenes.Track("a", "car", {0: (10.0, 0.0)}),
        scenes.Track("b", "car", {0: (20.0, 5.0)}),
        scenes.Track("c", "car", {0: (-15.0, -5.0)}),
    ])
    gt = build_ground_truth(scene.frames)
    preds = scenes.predict(scene, noise=0.0, score={"a": 0.9, "b": 0.7, "c": 0.6},
                           extra={0: [("fp", "car", (0.0, 20.0), 0.8)]})
    # shift the TPs by 0.3 m (all thresholds match) in the LiDAR x direction
    preds[0].boxes.center[:3, 0] += 0.3
    m = evaluate_detection(gt, results_from_predictions(preds, "detection"), classes=("car",))
    # By hand: precision on the devkit's recall grid r = 0.00 .. 1.00 is the curve through the points
    # (flat at 1 up to recall 1/3, then linear from (1/3, 1/2) to (2/3, 2/3) to (1, 3/4)); AP keeps
    # r = 0.11 .. 1.00, clips precision at 0.1 and rescales by 1 / 0.9.
    vals = []
    for i in range(11, 101):
        r = i / 100
        if r <= 1 / 3:
            p = 1.0
        elif r <= 2 / 3:
            p = 0.5 + (r - 1 / 3) * 3 * (2 / 3 - 0.5)
        else:
            p = 2 / 3 + (r - 2 / 3) * 3 * (0.75 - 2 / 3)
        vals.append(max(p - 0.1, 0.0))
    expected = sum(vals) / len(vals) / 0.9
    assert 0.6 < expected < 0.8
    car = m.per_class["car"]
    for th in (0.5, 1.0, 2.0, 4.0):
        assert car.ap_by_threshold[th] == pytest.approx(expected, abs=1e-9)
    assert m.mAP == pytest.approx(expected, abs=1e-9)
    assert car.ate == pytest.approx(0.3, abs=1e-6)
    assert car.ase == pytest.approx(0.0, abs=1e-9)
    assert car.aoe == pytest.approx(0.0, abs=1e-9)
    assert car.num_gt == 3 and car.num_pred == 4


def test_perfect_detections_ap_one_and_tp_errors(scenes):
    scene = scenes.Scene("0001", 5, [
        scenes.Track("1", "car", scenes.straight(10.0, 3.0, 1.0, 0.0, range(5))),
        scenes.Track("2", "pedestrian", scenes.straight(5.0, -3.0, 0.1, 0.0, range(5))),
        scenes.Track("3", "bicycle", scenes.straight(-12.0, 6.0, 0.5, 0.0, range(5))),
        scenes.Track("4", "traffic_cone", {k: (3.0, 8.0) for k in range(5)}),
    ], ego_speed=0.5)
    gt = build_ground_truth(scene.frames)
    m = evaluate_detection(gt, results_from_predictions(scenes.predict(scene, noise=0.01), "detection"))
    assert m.mAP == pytest.approx(1.0)
    assert m.per_class["car"].ate < 0.05
    assert np.isnan(m.per_class["traffic_cone"].aoe) and np.isnan(m.per_class["traffic_cone"].ave)
    # predictions carry zero velocity; the GT car moves at 10 m/s (finite differences)
    assert m.per_class["car"].ave == pytest.approx(10.0, rel=1e-3)
    assert m.frames == 5 and m.frames_without_results == 0


def test_empty_results_give_zero_not_a_crash(scenes):
    scene = scenes.Scene("0001", 3, [scenes.Track("1", "car", scenes.straight(10.0, 3.0, 1.0, 0.0, range(3)))])
    gt = build_ground_truth(scene.frames)
    m = evaluate_detection(gt, Results(ResultKind.DETECTION))
    assert m.mAP == 0.0
    assert m.per_class["car"].num_gt == 3
    assert m.per_class["car"].ate == 1.0
    assert m.frames_without_results == 3


def test_class_without_gt_scores_zero_ap(scenes):
    """The devkit's rule: a class absent from the GT gets AP 0 (not NaN), and counts in mAP."""
    scene = scenes.Scene("0001", 2, [scenes.Track("1", "car", {0: (5.0, 0.0), 1: (6.0, 0.0)})])
    gt = build_ground_truth(scene.frames)
    m = evaluate_detection(gt, results_from_predictions(scenes.predict(scene), "detection"),
                           classes=("car", "bicycle"))
    assert m.per_class["car"].ap == pytest.approx(1.0)
    assert m.per_class["bicycle"].ap == 0.0 and m.mAP == pytest.approx(0.5)


def test_missing_frame_counts_as_no_detections(scenes):
    scene = scenes.Scene("0001", 4, [scenes.Track("1", "car", scenes.straight(10.0, 3.0, 0.0, 0.0, range(4)))])
    gt = build_ground_truth(scene.frames)
    preds = scenes.predict(scene)
    del preds[2]
    m = evaluate_detection(gt, results_from_predictions(preds, "detection"), classes=("car",))
    assert m.frames_without_results == 1
    assert 0.5 < m.mAP < 1.0


def test_ranges_ignore_far_gt_and_far_predictions(scenes):
    """A car 50.5 m from the NovAtel origin (49 m from the LiDAR, mounted 1.5 m ahead) is ignored when
    missed; a far false positive too; a pedestrian at 45 m is out of its 40 m range."""
    near = scenes.Track("1", "car", {0: (20.0, 0.0)})
    far_car = scenes.Track("2", "car", {0: (50.5, 0.0)})
    far_ped = scenes.Track("3", "pedestrian", {0: (0.0, 45.0)})
    ped = scenes.Track("4", "pedestrian", {0: (0.0, 10.0)})
    scene = scenes.Scene("0001", 1, [near, far_car, far_ped, ped])
    gt = build_ground_truth(scene.frames)
    preds = scenes.predict(scene, drop={(0, "2"), (0, "3")},
                           extra={0: [("x", "car", (-51.0, 0.0), 0.9), ("y", "pedestrian", (41.0, 0.0), 0.9)]})
    m = evaluate_detection(gt, results_from_predictions(preds, "detection"), classes=("car", "pedestrian"))
    assert m.per_class["car"].num_gt == 1 and m.per_class["car"].num_pred == 1
    assert m.per_class["pedestrian"].num_gt == 1 and m.per_class["pedestrian"].num_pred == 1
    assert m.mAP == pytest.approx(1.0)
    # the same far car inside the range (49.5 m) counts as a miss
    scene2 = scenes.Scene("0001", 1, [near, scenes.Track("2", "car", {0: (49.5, 0.0)})])
    m2 = evaluate_detection(build_ground_truth(scene2.frames),
                            results_from_predictions(scenes.predict(scene2, drop={(0, "2")}), "detection"),
                            classes=("car",))
    assert m2.per_class["car"].num_gt == 2 and m2.mAP < 0.6


def test_unknown_result_token_is_an_error(scenes):
    scene = scenes.Scene("0001", 2, [scenes.Track("1", "car", {0: (5.0, 0.0), 1: (6.0, 0.0)})])
    other = scenes.Scene("0009", 1, [scenes.Track("1", "car", {0: (5.0, 0.0)})], frame_offset=500)
    gt = build_ground_truth(scene.frames)
    with pytest.raises(DataFormatError, match="000500"):
        evaluate_detection(gt, results_from_predictions(scenes.predict(other), "detection"))


def test_tracking_results_scored_as_detections(scenes):
    scene = scenes.Scene("0001", 3, [scenes.Track("1", "car", scenes.straight(10.0, 3.0, 1.0, 0.0, range(3)))])
    gt = build_ground_truth(scene.frames)
    m = evaluate_detection(gt, results_from_predictions(scenes.predict(scene), "tracking"), classes=("car",))
    assert m.mAP == pytest.approx(1.0)
