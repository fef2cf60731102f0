"""benchmarks/recall_by_side.py: recall per class and labelling side, and its matching rules."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from letvic.data.formats import open_dataset

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def _results(path: Path, shift=None, rename=None, score=0.9) -> Path:
    """A detection file with one box on every val GT box (world frame); ``shift`` / ``rename``: (token, index) ->
    metres moved in x / another class for that one box."""
    ds = open_dataset(FIXTURE, split="val")
    samples = {}
    for i in range(len(ds)):
        f = ds.get(i, load_points=False)
        boxes = f.gt.boxes.transform(f.vehicle.T_world_from_lidar, "world")
        rows = []
        for j in range(len(boxes)):
            c = boxes.center[j].copy()
            name = str(f.gt.class_name[j])
            if not name:
                continue
            if shift and (f.frame_id, j) in shift:
                c[0] += shift[(f.frame_id, j)]
            if rename and (f.frame_id, j) in rename:
                name = rename[(f.frame_id, j)]
            yaw = float(boxes.yaw[j])
            rows.append({"sample_token": f.frame_id, "translation": c.tolist(), "size": boxes.size[j].tolist(),
                         "rotation": [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)], "velocity": [0.0, 0.0],
                         "detection_name": name, "detection_score": score, "attribute_name": ""})
        samples[f.frame_id] = rows
    path.write_text(json.dumps({"meta": {"use_lidar": True}, "results": samples}))
    return path


def test_perfect_boxes_recall_everything_and_a_moved_or_renamed_box_is_missed(tmp_path, load_script):
    rs = load_script("benchmarks/recall_by_side.py")
    gt = rs.ground_truth(str(FIXTURE), "val")
    assert sum(len(g) for g in gt.values()) > 0
    from letvic.eval.results import read_results

    perfect = rs.recall(gt, read_results(_results(tmp_path / "p.json")), score=0.3, radius=2.0)
    assert all(v["recall"] == 1.0 for v in perfect.table().values()) and perfect.precision == 1.0
    assert {k.split("/")[1] for k in perfect.table()} <= set(rs.SIDES)
    # one in-range GT box: moved 3 m (beyond the radius) in one file, renamed in another
    token = next(t for t, g in gt.items() if len(g))
    ds = open_dataset(FIXTURE, split="val")
    frame = next(ds.get(i, load_points=False) for i in range(len(ds)) if ds.get(i, load_points=False).frame_id == token)
    xy0 = gt[token].boxes.center[0, :2]
    world = frame.gt.boxes.transform(frame.vehicle.T_world_from_lidar, "world").center[:, :2]
    j = int(np.argmin(np.hypot(*(world - xy0).T)))
    key = f"{gt[token].class_name[0]}/{gt[token].from_side[0]}"
    total = perfect.table()[key]["gt"]
    for kwargs in ({"shift": {(token, j): 3.0}}, {"rename": {(token, j): "traffic_cone" if gt[token].class_name[0]
                                                            != "traffic_cone" else "car"}}):
        r = rs.recall(gt, read_results(_results(tmp_path / "m.json", **kwargs)), score=0.3, radius=2.0)
        assert r.table()[key]["recall"] == (total - 1) / total
    # boxes below the score threshold do not count
    low = rs.recall(gt, read_results(_results(tmp_path / "l.json", score=0.2)), score=0.3, radius=2.0)
    assert all(v["recall"] == 0.0 for v in low.table().values()) and low.boxes == 0
    # the command line
    assert rs.main(["--data", str(FIXTURE), f"a={tmp_path / 'p.json'}"]) == 0
    assert rs.main(["--data", str(FIXTURE), f"a={tmp_path / 'missing.json'}"]) == 2
