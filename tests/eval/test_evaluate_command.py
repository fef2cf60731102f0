"""``letvic evaluate`` end to end on a tiny SPD root written by the SPD writer and read back by SPDDataset."""

import argparse
import json

import numpy as np
import pytest

from letvic.commands import evaluate as evaluate_command
from letvic.errors import DataFormatError
from letvic.data.spd_writer import SPDWriter
from letvic.data.structures import AgentFrame, AgentRole, CooperativePair, DatasetSplit, ObjectLabels, SequenceRecord
from letvic.eval.ground_truth import build_ground_truth, ground_truth_from_spd
from letvic.eval.results import results_from_predictions, write_results
from letvic.geometry.transforms import make_transform, rotation_z

def main(argv: list[str]) -> int:
    """``letvic evaluate ARGS`` through the command module alone (independent of the other commands)."""
    assert argv[0] == "evaluate"
    parser = argparse.ArgumentParser(prog="letvic evaluate")
    evaluate_command.add_arguments(parser)
    return evaluate_command.run(parser.parse_args(argv[1:]))


SPD_TYPE = {"car": "Car", "pedestrian": "Pedestrian", "bicycle": "Cyclist", "traffic_cone": "TrafficCone"}


def _record(scene, sequence_id: str) -> SequenceRecord:
    vehicle, infra, pairs = [], [], []
    for k, cf in enumerate(scene.frames):
        gt = cf.gt
        labels = ObjectLabels(gt.boxes, spd_type=[SPD_TYPE[c] for c in gt.class_name], track_id=gt.track_id)
        v = cf.vehicle
        pts = np.zeros((5, 4), np.float32)
        vehicle.append(AgentFrame(AgentRole.VEHICLE, v.frame_id, sequence_id, v.timestamp, pts, v.T_world_from_ego,
                                  v.T_ego_from_lidar, labels))
        iid = f"{5000 + int(v.frame_id):06d}"
        infra.append(AgentFrame(AgentRole.INFRASTRUCTURE, iid, "0" + sequence_id[1:], v.timestamp - 0.03, pts,
                                make_transform(rotation_z(1.0), [4300.0, -1200.0, 20.0])))
        pairs.append(CooperativePair(v.frame_id, iid, (0.0, 0.0), ObjectLabels(
            gt.boxes, spd_type=[SPD_TYPE[c] for c in gt.class_name], track_id=gt.track_id,
            from_side=["veh"] * len(gt))))
    return SequenceRecord(sequence_id, "0" + sequence_id[1:], vehicle, infra, pairs)


@pytest.fixture
def spd_root(tmp_path, scenes):
    val = scenes.Scene("0001", 6, [
        scenes.Track("000011", "car", scenes.straight(10.0, 3.0, 1.0, 0.0, range(6))),
        scenes.Track("000012", "pedestrian", scenes.straight(5.0, -3.0, 0.1, 0.0, range(6))),
        scenes.Track("000013", "traffic_cone", {k: (6.0, 6.0) for k in range(6)}),
        scenes.Track("000014", "bicycle", scenes.straight(-10.0, 8.0, 0.4, 0.0, range(6))),
    ], ego_speed=0.5)
    train = scenes.Scene("0002", 2, [scenes.Track("000021", "car", {0: (5.0, 0.0), 1: (6.0, 0.0)})],
                         frame_offset=100)
    root = tmp_path / "spd"
    with SPDWriter(root) as writer:
        writer.add_sequence(_record(val, "0001"))
        writer.add_sequence(_record(train, "1002"))
        writer.finish(DatasetSplit(train=["1002"], val=["0001"]))
    return root, val


def test_ground_truth_from_spd_matches_frames(spd_root):
    root, val = spd_root
    from_disk = ground_truth_from_spd(root, "val")
    in_memory = build_ground_truth(val.frames)
    assert from_disk.sample_tokens == in_memory.sample_tokens
    for t in in_memory.sample_tokens:
        a, b = from_disk.frames[t], in_memory.frames[t]
        np.testing.assert_allclose(a.boxes.center, b.boxes.center, atol=1e-4)
        np.testing.assert_allclose(a.ego_translation, b.ego_translation, atol=1e-6)
        assert list(a.class_name) == list(b.class_name)


def test_evaluate_tracking_json(spd_root, scenes, tmp_path, capsys):
    root, val = spd_root
    res = write_results(tmp_path / "res" / "tracking.json", results_from_predictions(scenes.predict(val), "tracking"))
    out = tmp_path / "metrics"
    assert main(["evaluate", "--data", str(root), "--split", "val", "--results", str(res), "--json",
                 "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"mAP", "AMOTA", "AMOTP", "MOTA", "IDS", "per_class"}
    assert summary["AMOTA"] == pytest.approx(1.0) and summary["IDS"] == 0
    assert summary["mAP"] == pytest.approx(1.0)  # over the tracking classes (the file has no cones)
    assert "traffic_cone" not in summary["per_class"]
    assert summary["per_class"]["car"]["AMOTA"] == pytest.approx(1.0)
    written = json.loads((out / "metrics.json").read_text())
    assert written["protocol"] == "spd-nuscenes-v1" and written["tracking"]["per_class"]["car"]["IDS"] == 0


def test_evaluate_detection_table(spd_root, scenes, tmp_path, capsys):
    root, val = spd_root
    res = write_results(tmp_path / "det.json", results_from_predictions(scenes.predict(val), "detection"))
    assert main(["evaluate", "--data", str(root), "--results", str(res)]) == 0
    out = capsys.readouterr().out
    assert "traffic_cone" in out and "mean" in out and "AMOTA" not in out
    written = json.loads((tmp_path / "det.metrics.json").read_text())
    assert written["AMOTA"] is None
    assert written["per_class"]["traffic_cone"]["AP"] == pytest.approx(1.0)
    assert written["mAP"] == pytest.approx(1.0)


def test_evaluate_names_the_bad_entry(spd_root, tmp_path):
    root, _ = spd_root
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"meta": {}, "results": {"000100": []}}))  # a train frame
    with pytest.raises(DataFormatError, match=r"results\['000100'\]: unknown sample token"):
        main(["evaluate", "--data", str(root), "--split", "val", "--results", str(bad)])


def test_registered_in_the_cli_table():
    from letvic.cli import COMMANDS

    assert COMMANDS["evaluate"][0] == "letvic.commands.evaluate"
