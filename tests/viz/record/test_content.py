"""The format-free frame content: frames of reference, infrastructure points, vehicle-only frames, trails, colours."""

import numpy as np
import pytest

from letvic.eval.results import read_results
from letvic.geometry.transforms import transform_points
from letvic.viz.record.content import (OTHER_CLASS_ID, RecordedBoxes, TrackTrails, class_id, recorded_frame,
                                       track_rgb)


def test_track_colours_are_stable_and_differ():
    assert track_rgb("17") == track_rgb("17")
    colours = {track_rgb(str(i)) for i in range(50)}
    assert len(colours) >= 45  # a hash: a few collisions at most
    assert all(0 <= c <= 255 for rgb in colours for c in rgb)
    assert class_id("car") == 0 and class_id("bus") == OTHER_CLASS_ID


def test_frame_content(dataset, results_file):
    results = read_results(results_file, known_tokens=dataset.frame_ids)
    trails = TrackTrails(3.0)
    frame = dataset[0]
    origin = frame.vehicle.T_world_from_lidar[:3, 3]
    rec = recorded_frame(0, frame, results.samples[frame.frame_id], origin, trails)
    # predictions were written in the world frame; back in the vehicle frame they are the shifted GT
    gt = {str(t): c for t, c in zip(frame.gt.track_id, frame.gt.boxes.center)}
    assert len(rec.predictions) > 0
    for tid, c in zip(rec.predictions.track_id, rec.predictions.boxes.center):
        np.testing.assert_allclose(c, gt[tid[1:]] + [0.5, 0.0, 0.0], atol=1e-4)
    assert rec.predictions.boxes.frame == "vehicle_lidar"
    # the ego pose: the first frame of a sequence sits at the map origin; the world pose is recovered
    np.testing.assert_allclose(rec.T_map_from_lidar[:3, 3], 0.0, atol=1e-9)
    np.testing.assert_allclose(rec.T_world_from_lidar, frame.vehicle.T_world_from_lidar, atol=1e-9)
    # infrastructure points through the dataset's own T_veh_from_inf
    np.testing.assert_allclose(rec.infrastructure_points[:, :3],
                               transform_points(frame.T_veh_from_inf, frame.infrastructure.points)[:, :3], atol=1e-4)
    assert len(rec.vehicle_points) == len(frame.vehicle.points)
    assert rec.latency_s == pytest.approx(frame.latency_s) and rec.message_age_s == pytest.approx(frame.latency_s)
    assert not rec.vehicle_only and rec.infrastructure_frame_id == frame.infrastructure.frame_id
    assert set(rec.trails) == set(rec.predictions.track_id)
    assert len(rec.gt) == len(frame.gt) and np.isnan(rec.gt.score).all()
    labels = rec.predictions.labels()
    assert labels[0].startswith("t") and labels[0].endswith("0.80")


def test_vehicle_only_frames(dataset):
    index = dataset.frame_ids.index("000011")  # the fixture's frame without an infrastructure sweep
    frame = dataset[index]
    assert frame.infrastructure is None
    rec = recorded_frame(3, frame, None, np.zeros(3), TrackTrails())
    assert rec.vehicle_only and rec.latency_s is None and rec.message_age_s is None
    assert rec.infrastructure_points.shape == (0, 4) and len(rec.predictions) == 0
    # a vehicle-only model on a frame that has an infrastructure sweep: the sweep is shown, no latency
    other = dataset[0]
    rec = recorded_frame(0, other, None, np.zeros(3), TrackTrails(), vehicle_only=True)
    assert rec.vehicle_only and rec.latency_s is None and len(rec.infrastructure_points) > 0
    # a runtime passes the measured message age of a frame whose message carried no points
    rec = recorded_frame(0, frame, None, np.zeros(3), TrackTrails(), message_age_s=0.25, vehicle_only=False)
    assert not rec.vehicle_only and rec.message_age_s == 0.25 and rec.latency_s is None


def test_trails_keep_the_last_seconds_in_the_world_frame():
    trails = TrackTrails(seconds=1.0)
    for k in range(30):  # 10 Hz, a track moving 1 m per frame along world x
        trails.update(0.1 * k, np.array(["a"], dtype=object), np.array([[float(k), 0.0, 0.0]]))
    T_lidar_from_world = np.eye(4)
    T_lidar_from_world[0, 3] = -29.0  # the ego sits on the last centre
    out = trails.trails(["a", "gone"], T_lidar_from_world)
    assert list(out) == ["a"]
    np.testing.assert_allclose(out["a"][:, 0], np.arange(-10.0, 0.5, 1.0))  # 1 s back = 11 centres, oldest first
    trails.update(5.0, np.zeros(0, dtype=object), np.zeros((0, 3)))  # not seen for > 1 s: forgotten
    assert trails.trails(["a"], np.eye(4)) == {}
    with pytest.raises(ValueError):
        TrackTrails(-1.0)


def test_recorded_boxes_check_their_frame():
    from letvic.geometry.boxes import Boxes3D

    with pytest.raises(ValueError, match="vehicle_lidar"):
        RecordedBoxes(Boxes3D.empty("world"), np.zeros(0, object), np.zeros(0, object), np.zeros(0))
    boxes = RecordedBoxes(Boxes3D([[0, 0, 0]], [[4, 2, 1.5]], [np.pi / 2]), np.array(["car"], object),
                          np.array([""], object), np.array([0.5]))
    np.testing.assert_allclose(boxes.quaternions_xyzw(), [[0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]])
    assert boxes.labels() == ["car 0.50"]
    assert boxes.rgb().shape == (1, 3) and tuple(boxes.rgb((1, 2, 3))[0]) == (1, 2, 3)
