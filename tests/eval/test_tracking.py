"""Tracking metrics through the devkit: the nuScenes scenario set on tiny cooperative scenes."""

import numpy as np
import pytest

from letvic.errors import DataFormatError
from letvic.eval.ground_truth import build_ground_truth
from letvic.eval.metrics import evaluate_tracking
from letvic.eval.results import Results, ResultKind, results_from_predictions

N = 8


def _two_cars(scenes, ego_speed=0.5):
    """Two cars passing each other in opposite directions, 4 m apart laterally (they meet at frame 4)."""
    return scenes.Scene("0001", N, [
        scenes.Track("1", "car", scenes.straight(8.0, 2.0, 2.0, 0.0, range(N))),
        scenes.Track("2", "car", scenes.straight(24.0, -2.0, -2.0, 0.0, range(N))),
    ], ego_speed=ego_speed)


def _eval(scenes, scene, **predict_kwargs):
    gt = build_ground_truth(scene.frames)
    return evaluate_tracking(gt, results_from_predictions(scenes.predict(scene, **predict_kwargs), "tracking"))


def test_perfect_tracks(scenes):
    m = _eval(scenes, _two_cars(scenes), noise=1e-3)
    car = m.per_class["car"]
    assert car.amota == pytest.approx(1.0)
    assert car.amotp == pytest.approx(0.0, abs=5e-3)
    assert car.ids == 0 and car.frag == 0 and car.fp == 0 and car.fn == 0
    assert car.recall == pytest.approx(1.0) and car.mota == pytest.approx(1.0)
    assert m.mean.amota == pytest.approx(1.0) and m.mean.ids == 0
    # classes without GT are undefined, not zero
    assert np.isnan(m.per_class["pedestrian"].amota)


def test_dropped_frame_inside_a_track_is_interpolated(scenes):
    """The devkit's loader fills a gap between two boxes of a predicted track: nothing is lost."""
    m = _eval(scenes, _two_cars(scenes), drop={(3, "1")})
    car = m.per_class["car"]
    assert car.fn == 0 and car.frag == 0
    assert car.amota == pytest.approx(1.0)


def test_dropped_last_frame_is_a_miss(scenes):
    m = _eval(scenes, _two_cars(scenes), drop={(N - 1, "1")})
    car = m.per_class["car"]
    assert car.fn == 1 and car.tp == 2 * N - 1 and car.ids == 0
    assert car.amota < 1.0
    assert car.recall == pytest.approx((2 * N - 1) / (2 * N))


def test_dropped_gt_frame_is_interpolated_too(scenes):
    scene = _two_cars(scenes)
    # the GT of car 1 is missing in frame 3 (e.g. not labelled), the prediction is there
    scene.tracks[0].positions.pop(3)
    scene.frames = [scene._frame(k) for k in range(N)]
    m = _eval(scenes, scene)
    car = m.per_class["car"]
    assert car.gt == 2 * N  # interpolated GT box back
    assert car.fp == 0 and car.amota == pytest.approx(1.0)


def test_id_swap_between_crossing_objects(scenes):
    """From frame 4 on, the tracker swaps the two ids as the cars pass: 2 identity switches."""
    rename = {}
    for k in range(4, N):
        rename[(k, "1")] = "p2"
        rename[(k, "2")] = "p1"
    m = _eval(scenes, _two_cars(scenes), rename=rename)
    car = m.per_class["car"]
    assert car.ids == 2
    assert car.fp == 0 and car.fn == 0
    assert car.amota < 1.0


def test_false_positives_lower_amota(scenes):
    scene = _two_cars(scenes)
    clean = _eval(scenes, scene, score=0.6)
    fps = {k: [("ghost", "car", (15.0, 15.0 + 0.5 * k), 0.9)] for k in range(N)}
    noisy = _eval(scenes, scene, score=0.6, extra=fps)
    assert clean.per_class["car"].amota == pytest.approx(1.0)
    assert noisy.per_class["car"].fp == N
    assert noisy.per_class["car"].amota < clean.per_class["car"].amota


def test_track_score_is_averaged_over_the_track(scenes):
    """A ghost track with one box at 0.99 and the rest at 0.1 has the track score 0.21 (the devkit
    loader's mean), below the true tracks' 0.6: it enters no recall threshold and AMOTA stays 1.
    Scored per box, its 0.99 box would be a false positive at every threshold."""
    scene = _two_cars(scenes)
    low_mean = {k: [("ghost", "car", (15.0, 15.0), 0.99 if k == 0 else 0.1)] for k in range(N)}
    m = _eval(scenes, scene, score=0.6, extra=low_mean)
    # mean ghost score ~0.21 < 0.6: the ghost is below every threshold that true tracks need
    assert m.per_class["car"].amota == pytest.approx(1.0)


def test_empty_results_zero_not_crash(scenes):
    gt = build_ground_truth(_two_cars(scenes).frames)
    m = evaluate_tracking(gt, Results(ResultKind.TRACKING))
    car = m.per_class["car"]
    assert car.amota == 0.0 and car.mota == 0.0 and car.amotp == 2.0
    assert car.fn == 2 * N
    assert m.frames_without_results == N


def test_ranges_ignore_far_gt_and_far_predictions(scenes):
    """A missed car beyond 50 m of the NovAtel origin and a ghost track beyond it are ignored."""
    scene = scenes.Scene("0001", 4, [
        scenes.Track("1", "car", scenes.straight(10.0, 0.0, 1.0, 0.0, range(4))),
        scenes.Track("2", "car", {k: (-51.0, 0.0) for k in range(4)}),
        scenes.Track("3", "pedestrian", {k: (0.0, 40.5) for k in range(4)}),
        scenes.Track("4", "pedestrian", {k: (0.0, 10.0) for k in range(4)}),
    ])
    ghosts = {k: [("g", "car", (0.0, 55.0), 0.9), ("h", "pedestrian", (42.0, 0.0), 0.9)] for k in range(4)}
    m = _eval(scenes, scene, drop={(k, t) for k in range(4) for t in ("2", "3")}, extra=ghosts)
    for cls in ("car", "pedestrian"):
        c = m.per_class[cls]
        assert c.gt == 4 and c.fn == 0 and c.fp == 0 and c.amota == pytest.approx(1.0), cls


def test_devkit_global_tracking_names_reset(scenes):
    """Another user of the devkit left its module-global tracking names unusable: we set them again."""
    from nuscenes.eval.tracking import data_classes

    data_classes.TRACKING_NAMES = ["truck"]
    m = _eval(scenes, _two_cars(scenes))
    assert m.per_class["car"].amota == pytest.approx(1.0)


def test_detection_results_rejected_and_unknown_tokens(scenes):
    scene = _two_cars(scenes)
    gt = build_ground_truth(scene.frames)
    with pytest.raises(ValueError, match="tracking results"):
        evaluate_tracking(gt, results_from_predictions(scenes.predict(scene), "detection"))
    other = scenes.Scene("0002", 1, [scenes.Track("1", "car", {0: (5.0, 0.0)})], frame_offset=900)
    with pytest.raises(DataFormatError, match="000900"):
        evaluate_tracking(gt, results_from_predictions(scenes.predict(other), "tracking"))


def test_two_sequences_are_separate_scenes(scenes):
    """The same track ids in two sequences are different objects (one scene per sequence)."""
    a = _two_cars(scenes)
    b = scenes.Scene("0002", N, [scenes.Track("1", "car", scenes.straight(-10.0, 5.0, 1.0, 0.0, range(N)))],
                     frame_offset=100)
    gt = build_ground_truth(a.frames + b.frames)
    preds = scenes.predict(a) + scenes.predict(b)
    m = evaluate_tracking(gt, results_from_predictions(preds, "tracking"))
    car = m.per_class["car"]
    assert car.gt == 3 * N and car.ids == 0 and car.amota == pytest.approx(1.0)


def test_parallel_workers_give_the_same_metrics(scenes):
    """Forked workers (per class / per class and threshold) change nothing in the numbers."""
    from letvic.eval.metrics import evaluate_detection

    scene = scenes.Scene("0001", N, [
        scenes.Track("1", "car", scenes.straight(8.0, 2.0, 2.0, 0.0, range(N))),
        scenes.Track("2", "pedestrian", scenes.straight(4.0, -6.0, 0.1, 0.1, range(N))),
        scenes.Track("3", "bicycle", scenes.straight(-9.0, 3.0, 0.5, 0.0, range(N))),
    ])
    gt = build_ground_truth(scene.frames)
    results = results_from_predictions(scenes.predict(scene, noise=0.4, drop={(N - 1, "2")}), "tracking")
    serial, parallel = evaluate_tracking(gt, results), evaluate_tracking(gt, results, workers=2)
    for cls in ("car", "pedestrian", "bicycle"):
        assert serial.per_class[cls] == parallel.per_class[cls]
    d1, d2 = evaluate_detection(gt, results), evaluate_detection(gt, results, workers=2)
    assert d1.to_json()["per_class"] == d2.to_json()["per_class"]  # (NaN-safe comparison)


def test_combined_evaluate_equals_the_separate_calls(scenes):
    from letvic.eval.metrics import evaluate, evaluate_detection

    scene = _two_cars(scenes)
    gt = build_ground_truth(scene.frames)
    results = results_from_predictions(scenes.predict(scene, noise=0.5, drop={(N - 1, "1")}), "tracking")
    det, trk = evaluate(gt, results, workers=2)
    sep_det = evaluate_detection(gt, results, classes=("car", "pedestrian", "bicycle"))
    sep_trk = evaluate_tracking(gt, results)
    assert det.to_json()["per_class"] == sep_det.to_json()["per_class"]
    assert trk.to_json()["per_class"] == sep_trk.to_json()["per_class"]
    det_only, none = evaluate(gt, results.as_detection())
    assert none is None and set(det_only.per_class) == {"car", "pedestrian", "bicycle", "traffic_cone"}
