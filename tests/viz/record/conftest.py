"""Fixtures of the recording tests: the SPD fixture, a tracking results file made from its ground truth (boxes
moved 0.5 m along x so that they differ from the GT), and readers of the two formats built on the libraries'
own readers (``rerun.chunk.RrdReader``, ``mcap.reader.make_reader``), given to the tests as fixtures that
return the function."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest

FIXTURE = Path(__file__).resolve().parents[2] / "fixtures/spd_mini"
#: the predicted boxes are the GT boxes moved by this much along the vehicle x axis (metres)
SHIFT_X = 0.5


@pytest.fixture
def spd_root() -> Path:
    return FIXTURE


@pytest.fixture
def dataset():
    from letvic.data.formats import open_dataset

    return open_dataset(FIXTURE)


def _gt_predictions(dataset):
    """Per frame id: the GT of the tracking classes as FramePredictions (vehicle frame), shifted by SHIFT_X,
    track ids "t<GT id>", score 0.8."""
    from letvic.eval.protocol import SPD_NUSCENES_V1
    from letvic.eval.results import FramePredictions
    from letvic.geometry.boxes import Boxes3D

    out = {}
    for i in range(len(dataset)):
        f = dataset.get(i, load_points=False)
        g = f.gt.select(np.array([c in SPD_NUSCENES_V1.tracking_classes for c in f.gt.class_name], dtype=bool))
        b = g.boxes
        boxes = Boxes3D(b.center + [SHIFT_X, 0.0, 0.0], b.size, b.yaw, b.velocity, b.frame)
        out[f.frame_id] = FramePredictions(f.frame_id, boxes, g.class_name, np.full(len(g), 0.8),
                                           f.vehicle.T_world_from_lidar, track_id=[f"t{t}" for t in g.track_id])
    return out


@pytest.fixture
def results_file(tmp_path, dataset) -> Path:
    from letvic.eval.results import results_from_predictions, write_results

    return write_results(tmp_path / "results" / "tracking.json",
                         results_from_predictions(_gt_predictions(dataset).values(), "tracking"))


def _read_rrd(path: Path) -> dict[str, list[dict]]:
    """Entity path -> its temporal rows (dicts of column name -> value), in ``vehicle_time`` order; static
    rows under the key ``"static:" + path``."""
    import rerun.chunk as rc

    rows: dict[str, list[dict]] = {}
    for chunk in rc.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        data = batch.to_pylist()
        key = ("static:" if chunk.is_static else "") + chunk.entity_path
        rows.setdefault(key, []).extend(data)
    for key, value in rows.items():
        if not key.startswith("static:"):
            value.sort(key=lambda r: r["vehicle_time"])
    return rows


def _read_mcap(path: Path) -> tuple[dict[str, str], dict[str, list[tuple[int, dict]]]]:
    """(topic -> schema name, topic -> [(log_time ns, decoded JSON message)] in file order)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        messages: dict[str, list[tuple[int, dict]]] = {t: [] for t in topics}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            messages[channel.topic].append((message.log_time, json.loads(message.data)))
    return topics, messages


def _cloud_points(message: dict) -> np.ndarray:
    """The (N, 4) float32 x, y, z, intensity of a decoded foxglove.PointCloud message."""
    raw = base64.b64decode(message["data"])
    stride = message["point_stride"]
    assert len(raw) % stride == 0
    offsets = {f["name"]: f["offset"] for f in message["fields"]}
    arr = np.frombuffer(raw, dtype=np.uint8).reshape(-1, stride)
    cols = [arr[:, offsets[n]:offsets[n] + 4].copy().view("<f4").reshape(-1) for n in ("x", "y", "z", "intensity")]
    return np.stack(cols, axis=1) if cols[0].size else np.zeros((0, 4), np.float32)


@pytest.fixture(name="gt_predictions")
def gt_predictions_fixture():
    """``gt_predictions(dataset)``: see :func:`_gt_predictions`."""
    return _gt_predictions


@pytest.fixture(name="read_rrd")
def read_rrd_fixture():
    return _read_rrd


@pytest.fixture(name="read_mcap")
def read_mcap_fixture():
    return _read_mcap


@pytest.fixture(name="cloud_points")
def cloud_points_fixture():
    return _cloud_points
