import numpy as np
import pytest

from letvic.baselines.ab3dmot import (
    AB3DMOT,
    AB3DMOTConfig,
    ClassTrackingParams,
    Detections,
    TrackedObjects,
    TrackingFrame,
    track_sequence,
)
from letvic.errors import ConfigError
from letvic.geometry import Boxes3D, invert, make_transform, rotation_z

CAR = (4.0, 2.0, 1.5)


def dets(centers, yaws=(), names=None, scores=None, size=CAR, frame="vehicle_lidar") -> Detections:
    n = len(centers)
    if n == 0:
        return Detections.empty(frame)
    return Detections(
        Boxes3D(np.asarray(centers, float), [size] * n, np.asarray(yaws, float), frame=frame),
        names or ["car"] * n,
        scores if scores is not None else [0.9] * n,
    )


def test_straight_object_keeps_id_through_one_missed_frame():
    tracker = AB3DMOT()
    reported = {}
    for k in range(12):
        frame = dets([]) if k == 5 else dets([[k * 1.0, 0.0, 0.0]], [0.0])  # 10 m/s at 10 Hz, missed at frame 5
        out = tracker.step(frame)
        reported[k] = out
    # min_hits 3: reported from the third frame on; nothing while missed
    assert [len(reported[k]) for k in range(12)] == [0, 0, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1]
    ids = {int(i) for out in reported.values() for i in out.track_ids}
    assert ids == {1}
    assert len(tracker.tracks) == 1
    last = reported[11]
    assert last.boxes.center[0, 0] == pytest.approx(11.0, abs=0.05)
    assert last.boxes.velocity[0, 0] == pytest.approx(10.0, abs=0.3)  # m/s
    assert last.boxes.frame == "vehicle_lidar"


def test_two_missed_frames_end_the_track():
    tracker = AB3DMOT()  # car: max_age 2
    ids = []
    for k in range(10):
        frame = dets([]) if k in (4, 5) else dets([[k * 1.0, 0.0, 0.0]], [0.0])
        ids += tracker.step(frame).track_ids.tolist()
    assert ids[0] == 1 and ids[-1] == 2  # a new track after the gap
    assert set(ids) == {1, 2}


def test_two_crossing_objects_keep_their_ids():
    tracker = AB3DMOT()
    steps = 21
    id_of = {"a": set(), "b": set()}
    for k in range(steps):
        pa = np.array([-10.0 + k, -10.0 + k, 0.0])  # moving (+1, +1) m/frame, heading 45 deg
        pb = np.array([-10.0 + k, 10.0 - k, 0.0])  # moving (+1, -1) m/frame, heading -45 deg
        order = [pa, pb] if k % 2 else [pb, pa]  # the detector's output order means nothing
        yaws = [np.pi / 4, -np.pi / 4] if k % 2 else [-np.pi / 4, np.pi / 4]
        out = tracker.step(dets(order, yaws))
        for c, tid in zip(out.boxes.center, out.track_ids):
            who = "a" if np.linalg.norm(c - pa) < np.linalg.norm(c - pb) else "b"
            if k != 10:  # at k = 10 both are at the origin
                id_of[who].add(int(tid))
        if k >= 2:
            assert len(out) == 2
    assert len(id_of["a"]) == 1 and len(id_of["b"]) == 1
    assert id_of["a"] != id_of["b"]
    assert len(tracker.tracks) == 2


def test_false_positives_never_reach_min_hits():
    rng = np.random.default_rng(0)
    tracker = AB3DMOT()
    reported_ids = set()
    for k in range(15):
        centers = [[k * 1.0, 0.0, 0.0]]  # the real car
        centers.append([rng.uniform(-40, 40), rng.uniform(15, 40), 0.0])  # a one-frame ghost, somewhere else
        if k in (3, 4):
            centers.append([-20.0, -20.0, 0.0])  # a ghost seen twice: hits 2 < min_hits 3
        out = tracker.step(dets(centers, [0.0] * len(centers)))
        reported_ids |= set(out.track_ids.tolist())
        for c in out.boxes.center:
            assert abs(c[1]) < 1.0  # only the real car is ever reported
    assert reported_ids == {1}
    assert len(tracker.tracks) <= 3  # ghosts are deleted after max_age frames


def test_ghost_seen_three_times_is_reported():
    # the counterpart of the test above: three hits do confirm a track
    tracker = AB3DMOT()
    sizes = [len(tracker.step(dets([[5.0, 5.0, 0.0]], [0.0]))) for _ in range(3)]
    assert sizes == [0, 0, 1]


def test_world_frame_tracking_of_static_object_from_moving_ego():
    obj_world = np.array([30.0, 6.0, 0.5])
    frames, poses = [], []
    for k in range(15):
        T_world_from_lidar = make_transform(rotation_z(0.02 * k), [1.5 * k, 0.1 * k, 0.0])  # ego at 15 m/s, turning
        p = invert(T_world_from_lidar) @ np.r_[obj_world, 1.0]
        yaw = 0.3 - 0.02 * k  # heading 0.3 rad in the world
        frames.append(dets([p[:3]], [yaw]))
        poses.append(T_world_from_lidar)

    world = track_sequence(frames, poses, AB3DMOTConfig(tracking_frame=TrackingFrame.WORLD))
    ids = {int(i) for out in world for i in out.track_ids}
    assert ids == {1}
    last = world[-1]
    assert last.boxes.frame == "world"
    np.testing.assert_allclose(last.boxes.center[0], obj_world, atol=1e-6)
    assert last.boxes.yaw[0] == pytest.approx(0.3)
    assert np.abs(last.boxes.velocity).max() < 1e-6  # m/s

    # the released sensor-frame behaviour sees the ego motion as object motion
    sensor = track_sequence(frames, None, AB3DMOTConfig())
    assert sensor[-1].boxes.frame == "vehicle_lidar"
    assert sensor[-1].boxes.velocity[0, 0] < -10.0

    # back to the sensor frame on request
    back = last.transform(invert(poses[-1]), "vehicle_lidar")
    np.testing.assert_allclose(back.boxes.center, frames[-1].boxes.center, atol=1e-6)


def test_world_frame_needs_a_pose():
    tracker = AB3DMOT(AB3DMOTConfig(tracking_frame=TrackingFrame.WORLD))
    with pytest.raises(ValueError, match="T_world_from_sensor"):
        tracker.step(dets([[0.0, 0.0, 0.0]], [0.0]))
    # detections already in the world frame need none
    out = tracker.step(dets([[0.0, 0.0, 0.0]], [0.0], frame="world"))
    assert out.boxes.frame == "world"


def test_empty_frames_need_no_frame_name_or_pose():
    tracker = AB3DMOT(AB3DMOTConfig(tracking_frame=TrackingFrame.WORLD))
    assert len(tracker.step(Detections.empty("vehicle_lidar"))) == 0  # no pose needed: nothing to move
    sensor = AB3DMOT()
    boxes = [[0.0, 0.0, 0.0]]
    assert sensor.step(Detections.empty()).boxes.frame == "vehicle_lidar"  # fixes no frame yet
    for k in range(3):
        sensor.step(dets(boxes, [0.0], frame="infrastructure_lidar"))
    out = sensor.step(Detections.empty())  # default frame name "vehicle_lidar": not a frame change
    assert len(out) == 0 and out.boxes.frame == "infrastructure_lidar"
    assert sensor.step(dets(boxes, [0.0], frame="infrastructure_lidar")).track_ids.tolist() == [1]
    assert sensor.num_tracks_started == 1


def test_sensor_frame_refuses_changing_frames():
    tracker = AB3DMOT()
    tracker.step(dets([[0.0, 0.0, 0.0]], [0.0]))
    with pytest.raises(ValueError, match="frame"):
        tracker.step(dets([[0.0, 0.0, 0.0]], [0.0], frame="infrastructure_lidar"))


def test_classes_are_tracked_separately_with_their_parameters():
    tracker = AB3DMOT()
    for k in range(3):
        out = tracker.step(
            dets([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], [0.0, 0.0], names=["car", "pedestrian"], scores=[0.8, 0.6])
        )
        if k == 0:
            # pedestrian: min_hits 1, reported at birth; the car is not yet
            assert out.class_names.tolist() == ["pedestrian"]
    assert sorted(out.class_names.tolist()) == ["car", "pedestrian"]
    assert len(set(out.track_ids.tolist())) == 2  # one id counter for all classes
    assert len(tracker.tracks) == 2  # a car and a pedestrian at the same place are never associated
    np.testing.assert_allclose(sorted(out.scores), [0.6, 0.8])


def test_bicycle_uses_centre_distance():
    tracker = AB3DMOT()  # bicycle: Hungarian on centre distance <= 2 m
    for k in range(4):
        # 1.5 m jumps of a small box: no overlap from frame to frame, still within 2 m
        out = tracker.step(dets([[1.5 * k, 0.0, 0.0]], [0.0], names=["bicycle"], size=(1.0, 0.5, 1.0)))
    assert out.track_ids.tolist() == [1]


def test_unknown_class_and_bad_config():
    tracker = AB3DMOT()
    with pytest.raises(ConfigError, match="'truck'"):
        tracker.step(dets([[0.0, 0.0, 0.0]], [0.0], names=["truck"]))
    with pytest.raises(ConfigError):
        ClassTrackingParams(min_hits=0)
    with pytest.raises(ConfigError):
        AB3DMOTConfig(frame_interval_s=0.0)
    custom = AB3DMOTConfig(class_params={"truck": ClassTrackingParams(min_hits=1)})
    assert len(AB3DMOT(custom).step(dets([[0.0, 0.0, 0.0]], [0.0], names=["truck"]))) == 1


def test_min_score_and_reset():
    tracker = AB3DMOT(AB3DMOTConfig(min_score=0.5))
    for _ in range(3):
        out = tracker.step(dets([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]], [0.0, 0.0], scores=[0.9, 0.2]))
    assert len(out) == 1 and out.scores[0] == pytest.approx(0.9)
    tracker.reset()
    assert tracker.tracks == () and tracker.frame_count == 0
    tracker.step(dets([[0.0, 0.0, 0.0]], [0.0]))
    assert tracker.tracks[0].track_id == 1


def test_structures_validate_lengths():
    b = Boxes3D([[0.0, 0.0, 0.0]], [CAR], [0.0])
    with pytest.raises(ValueError):
        Detections(b, ["car", "car"], [0.5])
    with pytest.raises(ValueError):
        TrackedObjects(b, ["car"], [0.5], [1, 2])
    assert len(Detections.empty()) == 0 and len(TrackedObjects.empty("world")) == 0


def test_detections_from_class_indices():
    b = Boxes3D([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]], [CAR, CAR], [0.0, 0.0])
    d = Detections.from_class_indices(b, [0, 1], [0.9, 0.4])
    assert d.class_names.tolist() == ["car", "pedestrian"]
    d = Detections.from_class_indices(b, [1, 0], [0.9, 0.4], classes=("truck", "van"))
    assert d.class_names.tolist() == ["van", "truck"]
    with pytest.raises(ValueError, match="outside"):
        Detections.from_class_indices(b, [0, 4], [0.9, 0.4])


def test_random_streams_keep_invariants():
    rng = np.random.default_rng(11)
    names = np.array(["car", "pedestrian", "bicycle"])
    for _ in range(5):
        tracker = AB3DMOT()
        class_of_id = {}
        for _k in range(12):
            n = int(rng.integers(0, 8))
            centers = rng.uniform(-8, 8, (n, 3))
            cls = names[rng.integers(0, 3, n)].tolist()
            out = tracker.step(dets(centers, rng.uniform(-np.pi, np.pi, n), names=cls, scores=rng.uniform(0, 1, n)))
            ids = out.track_ids.tolist()
            assert ids == sorted(set(ids))  # unique and sorted
            assert len(out) <= n  # only tracks matched in this frame are reported
            for tid, name in zip(ids, out.class_names):
                assert class_of_id.setdefault(tid, name) == name  # an id never changes class
            assert all(t.time_since_update < 4 for t in tracker.tracks)  # max_age is at most 4
            assert tracker.num_tracks_started >= len(tracker.tracks)


def test_heading_flipped_for_one_frame_keeps_the_track():
    tracker = AB3DMOT()
    for k in range(8):
        yaw = 0.2 + (np.pi if k == 4 else 0.0)  # the detector flips the heading once
        out = tracker.step(dets([[k * np.cos(0.2), k * np.sin(0.2), 0.0]], [yaw]))
        if k >= 2:
            assert out.track_ids.tolist() == [1]
            assert abs(np.cos(out.boxes.yaw[0] - 0.2)) > 0.99  # along the heading line, never across it
    assert len(tracker.tracks) == 1
    assert out.boxes.velocity[0] @ [np.cos(0.2), np.sin(0.2)] == pytest.approx(10.0, abs=0.5)
