"""benchmarks/box_confusion.py: what a model's boxes of one class lie on."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def _box(token, xy, name, score):
    return {"sample_token": token, "translation": [float(xy[0]), float(xy[1]), 0.0], "size": [0.6, 1.7, 1.2],
            "rotation": [1.0, 0.0, 0.0, 0.0], "velocity": [0.0, 0.0], "detection_name": name,
            "detection_score": score, "attribute_name": ""}


def test_boxes_are_counted_on_the_nearest_gt_class_or_none(tmp_path, load_script, capsys):
    bc = load_script("benchmarks/box_confusion.py")
    gt = bc.ground_truth(str(FIXTURE), "val")
    # a frame whose first GT box lies inside the bicycle range of its ego
    token, frame = next((t, g) for t, g in gt.items() if len(g) and np.hypot(
        *(g.boxes.center[0, :2] - g.ego_translation[:2])) < 30)
    on = str(frame.class_name[0])
    xy = frame.boxes.center[0, :2]
    far = xy + 500.0  # outside the bicycle's class range around the ego: left out
    ego = frame.ego_translation[:2]
    d = np.hypot(*(frame.boxes.center[:, :2] - ego).T)
    assert d.min() > 2.5  # the ego's own position: no GT box within 2 m of it
    boxes = [_box(token, xy + 0.5, "bicycle", 0.75), _box(token, xy, "bicycle", 0.1),   # the second: below --score
             _box(token, far, "bicycle", 0.5),                                          # out of range: left out
             _box(token, xy, "car", 0.9),                                                # not a class asked for
             _box(token, ego, "bicycle", 0.25)]                                          # on nothing
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"meta": {"use_lidar": True}, "results": {token: boxes}}))
    from letvic.eval.results import read_results

    table = bc.confusion(gt, read_results(path), ["bicycle"], score=0.2, radius=2.0)
    assert table["bicycle"][on] == [0.75]
    assert table["bicycle"][bc.NONE] == [0.25]
    assert sum(len(v) for v in table["bicycle"].values()) == 2
    # a smaller radius leaves the shifted box on nothing
    assert on not in bc.confusion(gt, read_results(path), ["bicycle"], score=0.2, radius=0.5)["bicycle"]
    # the command line: a table, JSON, a named error for an unknown class and for a missing file
    assert bc.main(["--data", str(FIXTURE), f"a={path}"]) == 0
    assert bc.main(["--data", str(FIXTURE), "--json", f"a={path}"]) == 0
    assert bc.main(["--data", str(FIXTURE), "--classes", "bike", f"a={path}"]) == 2
    assert bc.main(["--data", str(FIXTURE), "--classes", ",", f"a={path}"]) == 2
    assert bc.main(["--data", str(FIXTURE), f"a={tmp_path / 'missing.json'}"]) == 2
    # a malformed file (a box without its size) and a NaN centre: errors naming the file and the field
    bad = tmp_path / "bad.json"
    broken = dict(boxes[0])
    del broken["size"]
    bad.write_text(json.dumps({"meta": {"use_lidar": True}, "results": {token: [broken]}}))
    assert bc.main(["--data", str(FIXTURE), f"a={bad}"]) == 2
    assert "bad.json, field 'size'" in capsys.readouterr().err
    nan = dict(boxes[0], translation=[float("nan"), 0.0, 0.0])
    bad.write_text(json.dumps({"meta": {"use_lidar": True}, "results": {token: [nan]}}))
    assert bc.main(["--data", str(FIXTURE), f"a={bad}"]) == 2
    assert "bad.json, field 'translation'" in capsys.readouterr().err
