"""The adapter itself: class-name mapping, and the categorical-id evaluation equals the devkit's plain one."""

import numpy as np
import pytest

from letvic.errors import ConfigError
from letvic.eval import devkit
from letvic.eval.ground_truth import build_ground_truth
from letvic.eval.metrics import _filtered_inputs
from letvic.eval.protocol import SPD_NUSCENES_V1
from letvic.eval.results import results_from_predictions


def test_names_map_onto_the_devkit_lists():
    from nuscenes.eval.detection.constants import DETECTION_NAMES

    for c in SPD_NUSCENES_V1.detection_classes:
        assert devkit.nuscenes_name(c) in DETECTION_NAMES
        assert devkit.LETVIC_NAME[devkit.nuscenes_name(c)] == c
    with pytest.raises(ConfigError, match="truck"):
        devkit.nuscenes_name("truck")


def test_categorical_ids_change_no_value(scenes):
    """Misses, fragments, id switches and false positives over two sequences: every per-threshold
    metric of the faster evaluation equals the devkit's unmodified TrackingEvaluation."""
    from nuscenes.eval.tracking.algo import TrackingEvaluation

    n = 12
    a = scenes.Scene("0001", n, [
        scenes.Track("1", "car", scenes.straight(8.0, 2.0, 2.0, 0.0, range(n))),
        scenes.Track("2", "car", scenes.straight(30.0, -2.0, -2.0, 0.0, range(n))),
        scenes.Track("3", "car", scenes.straight(-20.0, 8.0, 0.5, 0.0, range(2, 10))),
    ])
    b = scenes.Scene("0002", n, [scenes.Track("1", "car", scenes.straight(-10.0, 5.0, 1.0, 0.0, range(n)))],
                     frame_offset=100)
    rename = {(k, "1"): "p2" for k in range(6, n)} | {(k, "2"): "p1" for k in range(6, n)}
    drop = {(4, "3"), (5, "3"), (n - 1, "2")}
    extra = {k: [(f"fp{k // 3}", "car", (12.0, 20.0 + k), 0.3 + 0.05 * k)] for k in range(n)}
    preds = scenes.predict(a, noise=0.3, score={"1": 0.9, "2": 0.6, "3": 0.4}, rename=rename, drop=drop,
                           extra=extra) + scenes.predict(b, noise=0.3, score=0.7, drop={(3, "1"), (4, "1")})
    gt = build_ground_truth(a.frames + b.frames)
    g, p, _ = _filtered_inputs(gt, results_from_predictions(preds, "tracking"), SPD_NUSCENES_V1, "tracking")
    work = devkit.prepare_tracking(g, p, SPD_NUSCENES_V1.tracking_classes, SPD_NUSCENES_V1)
    plain, fast = (
        devkit.accumulate_tracking(work.tracks_gt, work.tracks_pred, work.cfg, "car", cls).serialize()
        for cls in (TrackingEvaluation, devkit._CategoricalIdEvaluation)
    )
    assert set(plain) == set(fast)
    for key in plain:
        np.testing.assert_array_equal(np.asarray(plain[key], float), np.asarray(fast[key], float), err_msg=key)
    assert np.nanmax(np.asarray(plain["ids"], float)) >= 2 and np.nanmax(np.asarray(plain["frag"], float)) >= 1
