"""An MCAP recording of the SPD fixture, read back with the mcap package's own reader (``make_reader``)."""

import numpy as np
import pytest

from letvic.geometry.transforms import transform_points
from letvic.viz.record.foxglove_schemas import SCHEMAS
from letvic.viz.record.mcap_file import TOPICS
from letvic.viz.record.recorder import record_run


@pytest.fixture
def recording(tmp_path, dataset, gt_predictions):
    predictions = gt_predictions(dataset)
    summary = record_run(dataset, predictions, tmp_path / "run.mcap")
    return summary, predictions


def _conforms(value, schema, where="message"):
    """Assert that ``value`` has only the properties, and the JSON types, its JSON Schema names."""
    types = schema.get("type")
    types = [types] if isinstance(types, str) else (types or [])
    kinds = {"object": dict, "array": list, "string": str, "boolean": bool, "null": type(None)}
    if value is None:
        assert "null" in types, where
        return
    if "number" in types and isinstance(value, (int, float)) and not isinstance(value, bool):
        return
    if "integer" in types and isinstance(value, int) and not isinstance(value, bool):
        assert value >= schema.get("minimum", value), where
        return
    assert any(isinstance(value, kinds[t]) for t in types if t in kinds), (where, types, value)
    if isinstance(value, dict) and "properties" in schema:
        extra = set(value) - set(schema["properties"])
        assert not extra, (where, extra)
        for key, v in value.items():
            _conforms(v, schema["properties"][key], f"{where}.{key}")
    if isinstance(value, list) and "items" in schema:
        for i, v in enumerate(value):
            _conforms(v, schema["items"], f"{where}[{i}]")


def test_channels_schemas_counts_and_time(recording, dataset, read_mcap, cloud_points):
    summary, predictions = recording
    topics, messages = read_mcap(summary.path)
    assert topics == TOPICS
    assert set(SCHEMAS) == set(TOPICS.values())
    frames = [dataset[i] for i in range(len(dataset))]
    expected_ns = [int(round(f.vehicle.timestamp * 1e6)) * 1000 for f in frames]
    for topic, items in messages.items():
        assert [t for t, _ in items] == expected_ns, topic  # one message per frame at the vehicle time
        for _, message in items:
            _conforms(message, SCHEMAS[topics[topic]], topic)
    assert all(a < b for a, b in zip(expected_ns, expected_ns[1:]))
    for k, f in enumerate(frames):
        veh = cloud_points(messages["/vehicle/points"][k][1])
        inf = cloud_points(messages["/infrastructure/points"][k][1])
        np.testing.assert_allclose(veh, f.vehicle.points, atol=1e-6)
        if f.infrastructure is None:
            assert len(inf) == 0
        else:
            np.testing.assert_allclose(inf[:, :3], transform_points(f.T_veh_from_inf, f.infrastructure.points)[:, :3],
                                       atol=1e-4)
        gt = messages["/gt/boxes"][k][1]
        assert len(gt["entities"]) == len(f.gt) and gt["deletions"][0]["type"] == 1
        tracks = messages["/tracks/boxes"][k][1]["entities"]
        pred = predictions[f.frame_id]
        assert sorted(e["id"] for e in tracks) == sorted(f"track/{t}" for t in pred.track_id)
        assert all(len(e["cubes"]) == 1 and e["frame_id"] == "vehicle_lidar" for e in tracks)
        assert sorted(e["texts"][0]["text"] for e in tracks) == sorted(
            f"{t} {c} 0.80" for t, c in zip(pred.track_id, pred.class_name))
        lines = messages["/tracks/trajectories"][k][1]["entities"]
        assert len(lines) == len(pred.boxes)
        info = messages["/letvic/frame"][k][1]
        assert info["frame_id"] == f.frame_id and info["vehicle_only"] == (f.infrastructure is None)
        assert info["vehicle_points"] == len(veh) and info["predicted_boxes"] == len(pred.boxes)
        if f.infrastructure is None:
            assert info["latency_s"] is None and info["message_age_s"] is None
        else:
            assert info["latency_s"] == pytest.approx(f.latency_s)
        tf = messages["/tf"][k][1]
        assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("map", "vehicle_lidar")


def test_track_colours_are_stable(recording, read_mcap):
    summary, _ = recording
    _, messages = read_mcap(summary.path)
    colour_of = {}
    for _, message in messages["/tracks/boxes"]:
        for entity in message["entities"]:
            colour = tuple(entity["cubes"][0]["color"][c] for c in "rgb")
            assert colour_of.setdefault(entity["id"], colour) == colour
    assert len(colour_of) > 1
