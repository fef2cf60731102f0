"""benchmarks/roadside_oracle.py: a model's results with its roadside-only objects replaced by their GT."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from letvic.data.formats import open_dataset
from letvic.eval.ground_truth import GroundTruthFrame
from letvic.eval.results import Results, ResultKind, SampleBoxes
from letvic.geometry.boxes import Boxes3D

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def _boxes(xs) -> Boxes3D:
    n = len(xs)
    return Boxes3D(np.c_[np.asarray(xs, float), np.zeros(n), np.zeros(n)], np.tile([4.0, 1.8, 1.5], (n, 1)),
                   np.zeros(n), frame="world")


def _frame(xs, ids, sides):
    return GroundTruthFrame("t", "seq", 0.0, np.zeros(3), _boxes(xs), np.array(["car"] * len(xs), dtype=object),
                            np.array(ids, dtype=object), np.array(sides, dtype=object))


def test_roadside_only_boxes_are_replaced_and_keep_the_models_track_id(load_script):
    ro = load_script("benchmarks/roadside_oracle.py")
    # GT object "a" at x = 0: seen by the vehicle in frame 1, roadside-only in frame 2; "b" at x = 20: roadside-only
    # in both frames; "c" at x = 40: the vehicle's
    gt = {"1": _frame([0.0, 20.0, 40.0], ["a", "b", "c"], ["veh_inf", "inf", "veh"]),
          "2": _frame([0.5, 20.0, 40.0], ["a", "b", "c"], ["inf", "inf", "veh"])}
    # the model holds "a" as track 7 in both frames (1.5 m off in frame 2), "c" as track 9, and a false box at 60 m
    samples = {"1": SampleBoxes("1", _boxes([0.2, 40.0, 60.0]), ["car"] * 3, [0.9, 0.8, 0.4], ["7", "9", "5"]),
               "2": SampleBoxes("2", _boxes([2.0, 40.0, 60.0]), ["car"] * 3, [0.9, 0.8, 0.4], ["7", "9", "5"])}
    results = Results(ResultKind.TRACKING, samples)
    assert ro.inherited_ids(results, gt, 2.0) == {"a": "7", "c": "9"}  # frame 1 only: "a" is roadside-only in 2
    oracle = ro.with_oracle(results, gt, 2.0)
    f1, f2 = oracle.samples["1"], oracle.samples["2"]
    # frame 1: the model's three boxes stay, "b" comes in as a GT box of score 1 under an oracle id
    assert list(f1.track_id) == ["7", "9", "5", "oracle-b"]
    assert f1.boxes.center[3, 0] == 20.0 and f1.score[3] == 1.0
    # frame 2: the model's box on "a" is replaced by "a"'s GT box under the model's own id; "b" added again
    assert sorted(f2.track_id) == ["5", "7", "9", "oracle-b"]
    k = list(f2.track_id).index("7")
    assert f2.boxes.center[k, 0] == 0.5 and f2.score[k] == 1.0
    # one model track matched to two objects: where both are roadside-only in a frame, only the first inherits it
    gt2 = {"1": _frame([0.0, 20.0], ["a", "b"], ["veh", "veh"]),
           "2": _frame([0.0, 20.0], ["a", "b"], ["inf", "inf"])}
    one = Results(ResultKind.TRACKING,
                  {"1": SampleBoxes("1", _boxes([0.0, 20.0]), ["car"] * 2, [0.9, 0.8], ["7", "7"])})
    assert sorted(ro.with_oracle(one, gt2, 2.0).samples["2"].track_id) == ["7", "oracle-b"]
    # as a detection file: the same boxes, no ids
    det = ro.with_oracle(Results(ResultKind.DETECTION, {t: SampleBoxes(t, s.boxes, s.class_name, s.score)
                                                         for t, s in samples.items()}), gt, 2.0)
    assert len(det.samples["2"]) == 4 and set(det.samples["2"].track_id) == {""}
    # beyond a 1 m radius the model's box on "a" in frame 2 matches nothing, but the oracle takes its id there:
    # it goes all the same (no track id twice in a frame)
    far = ro.with_oracle(results, gt, 1.0).samples["2"]
    assert sorted(far.track_id) == ["5", "7", "9", "oracle-b"] and 2.0 not in far.boxes.center[:, 0]


def _roadside_pedestrian(tmp_path: Path) -> Path:
    """The fixture with its pedestrian (track 000903, in range) labelled by the roadside only."""
    root = tmp_path / "spd"
    shutil.copytree(FIXTURE, root)
    for label in (root / "cooperative" / "label").glob("*.json"):
        boxes = json.loads(label.read_text())
        for box in boxes:
            if box["track_id"] == "000903":
                box["from_side"] = "inf"
        label.write_text(json.dumps(boxes))
    return root


def _write(root: Path, path: Path, kind: str, drop_side: str | None) -> None:
    """A results file with one box per val GT box (world frame), leaving out the GT of ``drop_side``."""
    ds = open_dataset(root, split="val")
    samples = {}
    for i in range(len(ds)):
        f = ds.get(i, load_points=False)
        boxes = f.gt.boxes.transform(f.vehicle.T_world_from_lidar, "world")
        rows = []
        for j in range(len(boxes)):
            if f.gt.from_side[j] == drop_side:
                continue
            yaw = float(boxes.yaw[j])
            row = {"sample_token": f.frame_id, "translation": boxes.center[j].tolist(), "size": boxes.size[j].tolist(),
                   "rotation": [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)], "velocity": [0.0, 0.0]}
            name = str(f.gt.class_name[j])
            if kind == "tracking":
                row.update(tracking_id=str(f.gt.track_id[j]), tracking_name=name, tracking_score=0.9)
            else:
                row.update(detection_name=name, detection_score=0.9, attribute_name="")
            rows.append(row)
        samples[f.frame_id] = rows
    path.write_text(json.dumps({"meta": {"use_lidar": True}, "results": samples}))


def test_a_model_blind_to_the_roadside_gets_its_objects_back(tmp_path, load_script, capsys):
    ro = load_script("benchmarks/roadside_oracle.py")
    root = _roadside_pedestrian(tmp_path)
    folder = tmp_path / "blind"
    folder.mkdir()
    for kind in ("detection", "tracking"):
        _write(root, folder / f"{kind}.json", kind, drop_side="inf")
    assert ro.main(["--data", str(root), "--json", "--out", str(tmp_path / "oracle"), f"blind={folder}"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["roadside_only_gt"] > 0
    own, oracle = out["rows"]["blind"], out["rows"]["blind + roadside-only oracle"]
    assert own["AP"]["pedestrian"] == 0.0 and oracle["AP"]["pedestrian"] > 0.9
    assert own["AP"]["car"] == oracle["AP"]["car"] > 0.9  # what the vehicle sees is left as it was
    assert oracle["mAP"] > own["mAP"] and oracle["class_AMOTA"]["pedestrian"] > own["class_AMOTA"]["pedestrian"]
    assert (tmp_path / "oracle" / "blind" / "tracking.json").is_file()
    assert ro.main(["--data", str(root), f"x={tmp_path / 'missing'}"]) == 2
