"""Results files: writer, round trip, the exact submission format, and validation errors."""

import json

import numpy as np
import pytest

from letvic.errors import DataFormatError
from letvic.eval.results import (
    FramePredictions,
    ResultKind,
    quaternion_to_yaw,
    read_results,
    results_from_predictions,
    write_results,
    yaw_to_quaternion,
)
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import make_transform, rotation_z


def _scene(scenes):
    return scenes.Scene("0007", 4, [
        scenes.Track("11", "car", scenes.straight(12.0, 2.0, 1.0, 0.0, range(4)), yaw=0.4),
        scenes.Track("12", "bicycle", scenes.straight(-8.0, 5.0, 0.0, 0.5, range(4)), yaw=-1.2),
    ], ego_speed=0.8)


def test_round_trip_tracking(scenes, tmp_path):
    scene = _scene(scenes)
    preds = scenes.predict(scene, noise=0.05)
    results = results_from_predictions(preds, "tracking")
    path = write_results(tmp_path / "r.json", results)
    back = read_results(path, known_tokens=[f.frame_id for f in scene.frames])
    assert back.kind is ResultKind.TRACKING
    assert list(back.samples) == list(results.samples)
    for token, s in results.samples.items():
        b = back.samples[token]
        assert b.boxes.frame == "world"
        # written at the fixed precision of letvic.data.precision: metres and m/s to 1e-6, quaternion
        # components to 1e-10 (yaw within ~1e-10 rad), scores to 1e-9
        np.testing.assert_allclose(b.boxes.center, s.boxes.center, rtol=0, atol=1e-6)
        np.testing.assert_allclose(b.boxes.size, s.boxes.size, rtol=0, atol=1e-6)
        np.testing.assert_allclose(np.sin(b.boxes.yaw - s.boxes.yaw), 0.0, atol=1e-9)
        np.testing.assert_allclose(b.boxes.velocity, s.boxes.velocity, rtol=0, atol=1e-6)
        assert list(b.class_name) == list(s.class_name)
        assert list(b.track_id) == list(s.track_id)
        np.testing.assert_allclose(b.score, s.score, rtol=0, atol=1e-9)


def test_round_trip_detection(scenes, tmp_path):
    scene = _scene(scenes)
    results = results_from_predictions(scenes.predict(scene), "detection")
    back = read_results(write_results(tmp_path / "d.json", results))
    assert back.kind is ResultKind.DETECTION
    assert back.num_boxes == results.num_boxes == 8
    payload = json.loads((tmp_path / "d.json").read_text())
    entry = payload["results"]["000000"][0]
    assert set(entry) == {"sample_token", "translation", "size", "rotation", "velocity", "detection_name",
                          "detection_score", "attribute_name"}
    assert entry["attribute_name"] == ""


def test_entry_format_world_frame_size_and_quaternion(tmp_path):
    """A hand-made box: world translation through LiDAR -> NovAtel -> world, size [w, l, h], q [w, x, y, z]."""
    T_novatel_from_lidar = make_transform(rotation_z(np.pi / 2), [1.0, 0.0, 2.0])
    T_world_from_novatel = make_transform(np.eye(3), [100.0, 200.0, 10.0])
    pred = FramePredictions(
        frame_id="000042",
        boxes=Boxes3D([[5.0, 0.0, -1.0]], [[4.0, 2.0, 1.5]], [0.0], [[3.0, 0.0]], frame="vehicle_lidar"),
        class_name=["car"], score=[0.7], track_id=["t1"],
        T_world_from_lidar=T_world_from_novatel @ T_novatel_from_lidar,
    )
    write_results(tmp_path / "r.json", results_from_predictions([pred], "tracking"))
    entry = json.loads((tmp_path / "r.json").read_text())["results"]["000042"][0]
    # LiDAR (5, 0, -1) -> NovAtel (1 + 0, 0 + 5, 2 - 1) -> world (101, 205, 11).
    np.testing.assert_allclose(entry["translation"], [101.0, 205.0, 11.0], atol=1e-9)
    assert entry["size"] == [2.0, 4.0, 1.5]
    c = np.cos(np.pi / 4)
    np.testing.assert_allclose(entry["rotation"], [c, 0.0, 0.0, c], rtol=0, atol=1e-10)  # 10 decimals
    assert entry["rotation"] == [0.7071067812, 0.0, 0.0, 0.7071067812]
    np.testing.assert_allclose(entry["velocity"], [0.0, 3.0], rtol=0, atol=1e-6)
    assert entry["tracking_id"] == "t1" and entry["tracking_name"] == "car"
    assert entry["tracking_score"] == pytest.approx(0.7)
    assert entry["sample_token"] == "000042"


def test_values_are_written_at_the_fixed_precision(tmp_path):
    """Float noise (a few units in the last place) does not change the file; a sub-micrometre size stays > 0."""
    def write(path, eps):
        pred = FramePredictions(
            frame_id="000001",
            boxes=Boxes3D([[12.3456789012 + eps, -0.1 - 0.2, 1e-17 * (1 if eps else -1)]], [[4.2, 1.8, 2e-7]],
                          [-1.1195229730548681 + eps], [[0.1 + 0.2 + eps, 0.0]], frame="vehicle_lidar"),
            class_name=["car"], score=[1 / 3 + eps], track_id=["t"], T_world_from_lidar=np.eye(4))
        return write_results(path, results_from_predictions([pred], "tracking"))

    a = write(tmp_path / "a.json", 0.0)
    b = write(tmp_path / "b.json", 4e-15)
    assert a.read_bytes() == b.read_bytes()
    entry = json.loads(a.read_text())["results"]["000001"][0]
    assert entry["translation"] == [12.345679, -0.3, 0.0] and entry["size"] == [1.8, 4.2, 1e-06]
    assert entry["velocity"] == [0.3, 0.0] and entry["tracking_score"] == 0.333333333
    read_results(a)  # valid: every size > 0


def test_quaternion_yaw_round_trip():
    yaw = np.linspace(-np.pi + 1e-6, np.pi - 1e-6, 13)
    np.testing.assert_allclose(quaternion_to_yaw(yaw_to_quaternion(yaw)), yaw, atol=1e-12)


def test_empty_results_file(tmp_path):
    path = tmp_path / "empty.json"
    path.write_text(json.dumps({"meta": {"use_lidar": True}, "results": {}}))
    r = read_results(path)
    assert r.num_boxes == 0 and r.samples == {}


def _valid_payload():
    entry = {"sample_token": "000003", "translation": [1.0, 2.0, 0.5], "size": [1.9, 4.5, 1.6],
             "rotation": [1.0, 0.0, 0.0, 0.0], "velocity": [0.0, 0.0], "tracking_id": "7",
             "tracking_name": "car", "tracking_score": 0.5}
    second = json.loads(json.dumps(dict(entry, tracking_id="8")))  # a deep copy
    return {"meta": {}, "results": {"000003": [entry, second]}}


@pytest.mark.parametrize(
    "mutate, field, fragment",
    [
        (lambda e: e.update(tracking_name="truck"), "tracking_name", "unknown class 'truck'"),
        (lambda e: e.update(tracking_name="traffic_cone"), "tracking_name", "unknown class"),
        (lambda e: e["translation"].__setitem__(1, float("nan")), "translation", "not finite"),
        (lambda e: e.update(tracking_score=float("nan")), "tracking_score", "not finite"),
        (lambda e: e.pop("velocity"), "velocity", "missing field"),
        (lambda e: e.pop("tracking_id"), "tracking_id", "missing field"),
        (lambda e: e.update(size=[1.0, 0.0, 1.0]), "size", "> 0"),
        (lambda e: e.update(rotation=[0.0, 0.0, 0.0, 0.0]), "rotation", "zero quaternion"),
        (lambda e: e.update(sample_token="000004"), "sample_token", "differs"),
        (lambda e: e.update(translation=[1.0, 2.0]), "translation", "3 numbers"),
        (lambda e: e.update(tracking_id="7"), "tracking_id", "repeats results['000003'][0]"),
        (lambda e: e.update(tracking_id=""), "tracking_id", "non-empty"),
    ],
)
def test_validation_names_the_entry(tmp_path, mutate, field, fragment):
    payload = _valid_payload()
    mutate(payload["results"]["000003"][1])
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(payload))
    with pytest.raises(DataFormatError) as err:
        read_results(path, known_tokens=["000003"])
    msg = str(err.value)
    assert str(path) in msg
    assert "results['000003'][1]" in msg
    assert err.value.field == field
    assert fragment in msg


def test_unknown_sample_token(tmp_path):
    payload = _valid_payload()
    path = tmp_path / "r.json"
    path.write_text(json.dumps(payload))
    read_results(path, known_tokens=["000003"])  # valid as is
    with pytest.raises(DataFormatError, match=r"results\['000003'\]: unknown sample token") as err:
        read_results(path, known_tokens=["000001", "000002"])
    assert err.value.field == "sample_token"


def test_kind_mismatch_and_bad_json(tmp_path):
    path = tmp_path / "r.json"
    path.write_text(json.dumps(_valid_payload()))
    with pytest.raises(DataFormatError, match="expected a detection results file"):
        read_results(path, kind="detection")
    path.write_text("{not json")
    with pytest.raises(DataFormatError, match="not valid JSON"):
        read_results(path)
    path.write_text(json.dumps({"meta": {}}))
    with pytest.raises(DataFormatError, match="results"):
        read_results(path)


def test_too_many_boxes_per_sample(tmp_path):
    payload = _valid_payload()
    entry = payload["results"]["000003"][0]
    payload["results"]["000003"] = [dict(entry, tracking_id=str(i)) for i in range(501)]
    path = tmp_path / "r.json"
    path.write_text(json.dumps(payload))
    with pytest.raises(DataFormatError, match="at most 500"):
        read_results(path)


def test_writer_refuses_nan_and_missing_track_ids(tmp_path):
    pred = FramePredictions("000001", Boxes3D([[np.nan, 0, 0]], [[4, 2, 1.5]], [0.0]), ["car"], [0.5],
                            np.eye(4), track_id=["a"])
    with pytest.raises(ValueError):
        write_results(tmp_path / "x.json", results_from_predictions([pred], "tracking"))
    no_id = FramePredictions("000001", Boxes3D([[1, 0, 0]], [[4, 2, 1.5]], [0.0]), ["car"], [0.5], np.eye(4))
    with pytest.raises(ValueError, match="track id"):
        results_from_predictions([no_id], "tracking")
    results_from_predictions([no_id], "detection")  # detections need no ids


def test_from_tracker_and_detector_outputs(tmp_path):
    from letvic.data.objects import Detections, TrackedObjects

    boxes = Boxes3D([[5.0, 1.0, -1.0], [9.0, -2.0, -1.0]], [[4.5, 1.9, 1.6], [0.6, 0.6, 1.7]], [0.1, 0.2],
                    frame="vehicle_lidar")
    T = make_transform(rotation_z(0.3), [10.0, 20.0, 1.0])
    tracked = TrackedObjects(boxes, ["car", "pedestrian"], [0.9, 0.6], [7, 12])
    pred = FramePredictions.from_tracked("000005", tracked, T)
    assert list(pred.track_id) == ["7", "12"]
    back = read_results(write_results(tmp_path / "t.json", results_from_predictions([pred], "tracking")))
    np.testing.assert_allclose(back.samples["000005"].boxes.center, boxes.transform(T, "world").center, atol=1e-9)
    det = FramePredictions.from_detections("000005", Detections(boxes, ["car", "pedestrian"], [0.9, 0.6]), T)
    assert results_from_predictions([det], "detection").num_boxes == 2
