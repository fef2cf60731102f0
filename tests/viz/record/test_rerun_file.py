"""A Rerun recording of the SPD fixture, read back with rerun-sdk's own reader (``rerun.chunk.RrdReader``)."""

import numpy as np
import pytest

from letvic.viz.record.recorder import record_run

ENTITIES = {"/world/ego", "/world/ego/points/vehicle", "/world/ego/points/infrastructure", "/world/ego/gt",
            "/world/ego/tracks", "/world/ego/trajectories", "/infrastructure/latency_s",
            "/infrastructure/message_age_s", "/infrastructure/vehicle_only"}


@pytest.fixture
def recording(tmp_path, dataset, gt_predictions):
    predictions = gt_predictions(dataset)
    summary = record_run(dataset, predictions, tmp_path / "run.rrd")
    return summary, predictions


def test_entities_counts_and_time(recording, dataset, read_rrd):
    summary, predictions = recording
    assert summary.path.is_file() and summary.frames == len(dataset) and summary.sequences == 2
    rows = read_rrd(summary.path)
    assert ENTITIES <= set(rows)
    assert {"static:/world"} <= set(rows)  # view coordinates and the class annotation context
    frames = [dataset[i] for i in range(len(dataset))]
    n = len(frames)
    for entity in ENTITIES - {"/infrastructure/latency_s", "/infrastructure/message_age_s"}:
        assert len(rows[entity]) == n, entity
    # the time axis is the vehicle timestamps, to the microsecond, increasing
    times = [r["vehicle_time"] for r in rows["/world/ego/points/vehicle"]]
    expected = [np.datetime64(int(round(f.vehicle.timestamp * 1e6)), "us") for f in frames]
    assert [np.datetime64(t, "us") for t in times] == expected
    assert all(a < b for a, b in zip(times, times[1:]))
    assert [r["frame"] for r in rows["/world/ego/points/vehicle"]] == list(range(n))
    # per frame: points of both sides, GT and predicted boxes, one trajectory per track
    for f, veh, inf, gt, tracks, trajectories in zip(frames, rows["/world/ego/points/vehicle"],
                                                     rows["/world/ego/points/infrastructure"], rows["/world/ego/gt"],
                                                     rows["/world/ego/tracks"], rows["/world/ego/trajectories"]):
        assert len(veh["Points3D:positions"]) == len(f.vehicle.points)
        assert len(inf["Points3D:positions"]) == (0 if f.infrastructure is None else len(f.infrastructure.points))
        assert len(gt["Boxes3D:centers"]) == len(f.gt)
        pred = predictions[f.frame_id]
        assert len(tracks["Boxes3D:centers"]) == len(pred.boxes)
        assert sorted(tracks["Boxes3D:labels"]) == sorted(f"{t} {c} 0.80" for t, c in zip(pred.track_id,
                                                                                            pred.class_name))
        np.testing.assert_allclose(np.array(tracks["Boxes3D:centers"]).reshape(-1, 3), pred.boxes.center, atol=1e-4)
        assert len(trajectories["LineStrips3D:strips"]) == len(pred.boxes)
    # vehicle-only frames: the fixture's frame 000011 has no infrastructure sweep
    only = [r["Scalars:scalars"][0] for r in rows["/infrastructure/vehicle_only"]]
    assert only == [1.0 if f.infrastructure is None else 0.0 for f in frames]
    latency = [r["Scalars:scalars"][0] for r in rows["/infrastructure/latency_s"]]
    assert latency == pytest.approx([f.latency_s for f in frames if f.infrastructure is not None])


def test_track_colours_and_trajectories_follow_the_ids(recording, read_rrd):
    summary, _ = recording
    rows = read_rrd(summary.path)
    colour_of: dict[str, int] = {}
    for r in rows["/world/ego/tracks"]:
        for label, colour in zip(r["Boxes3D:labels"], r["Boxes3D:colors"]):
            tid = label.split()[0]
            assert colour_of.setdefault(tid, colour) == colour  # one colour per track id, every frame
    assert len(set(colour_of.values())) >= len(colour_of) - 1
    # a trajectory grows by one centre per frame of its sequence (the fixture's sequences are 0.4 s long)
    lengths = [max((len(s) for s in r["LineStrips3D:strips"]), default=0) for r in rows["/world/ego/trajectories"]]
    assert lengths == [1, 2, 3, 4, 1, 2, 3]


def test_ego_pose_is_a_transform(recording, dataset, read_rrd):
    summary, _ = recording
    rows = read_rrd(summary.path)["/world/ego"]
    first = dataset[0].vehicle.T_world_from_lidar
    second = dataset[1].vehicle.T_world_from_lidar
    # the first frame of the sequence is the map origin
    np.testing.assert_allclose(np.reshape(rows[0]["Transform3D:translation"], 3), 0.0, atol=1e-5)
    np.testing.assert_allclose(np.reshape(rows[1]["Transform3D:translation"], 3), second[:3, 3] - first[:3, 3],
                               atol=1e-3)
    np.testing.assert_allclose(np.array(rows[1]["Transform3D:mat3x3"]).reshape(3, 3).T, second[:3, :3], atol=1e-5)
