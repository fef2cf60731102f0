"""Ground truth: world frame through LiDAR -> NovAtel -> world, ego origin, fallbacks, velocities."""

import numpy as np
import pytest

from letvic.data.structures import ObjectLabels
from letvic.eval.filtering import ego_distance, in_class_range
from letvic.eval.ground_truth import build_ground_truth
from letvic.eval.protocol import SPD_NUSCENES_V1
from letvic.geometry.boxes import Boxes3D


def test_world_frame_and_ego_origin(scenes):
    scene = scenes.Scene("0003", 3, [scenes.Track("1", "car", scenes.straight(20.0, -4.0, 1.0, 0.0, range(3)))],
                         ego_speed=2.0)
    gt = build_ground_truth(scene.frames)
    assert gt.sample_tokens == ["000000", "000001", "000002"]
    for k, token in enumerate(gt.sample_tokens):
        f = gt.frames[token]
        assert f.boxes.frame == "world" and f.sequence_id == "0003"
        np.testing.assert_allclose(f.boxes.center[0], scene.scene_to_world((20.0 + k, -4.0)), atol=1e-9)
        # ego origin = NovAtel translation, not the LiDAR's (mounted 1.5 m ahead)
        np.testing.assert_allclose(f.ego_translation, scene.T_world_from_ego(k)[:3, 3])
        assert ego_distance(f.boxes, f.ego_translation)[0] == pytest.approx(np.hypot(20.0 + k - 2.0 * k, 4.0))


def test_sequences_sorted_by_time(scenes):
    a = scenes.Scene("0002", 3, [scenes.Track("1", "car", {0: (5, 0), 1: (6, 0), 2: (7, 0)})], frame_offset=100)
    b = scenes.Scene("0001", 2, [scenes.Track("1", "car", {0: (5, 0), 1: (6, 0)})], frame_offset=10)
    frames = [a.frames[2], b.frames[1], a.frames[0], b.frames[0], a.frames[1]]
    gt = build_ground_truth(frames)
    assert gt.sequences() == {"0001": ["000010", "000011"], "0002": ["000100", "000101", "000102"]}


def test_velocity_is_nuscenes_finite_difference(scenes):
    # 1 m per 0.1 s frame along scene x; a single-frame object has NaN velocity.
    scene = scenes.Scene("0001", 4, [
        scenes.Track("1", "car", scenes.straight(10.0, 0.0, 1.0, 0.0, range(4))),
        scenes.Track("2", "pedestrian", {2: (3.0, 3.0)}),
    ])
    gt = build_ground_truth(scene.frames)
    R = (scene.T_world_from_ego(0))[:2, :2]
    expected = R @ np.array([10.0, 0.0])
    for token in gt.sample_tokens:
        f = gt.frames[token]
        car = list(f.track_id).index("1")
        np.testing.assert_allclose(f.boxes.velocity[car], expected, rtol=1e-5)
    ped = gt.frames["000002"]
    assert np.all(np.isnan(ped.boxes.velocity[list(ped.track_id).index("2")]))


def test_fallbacks_are_counted(scenes):
    scene = scenes.Scene("0001", 1, [scenes.Track("1", "car", {0: (5.0, 0.0)})])
    cf = scene.frames[0]
    b = cf.gt.boxes
    boxes = Boxes3D(
        np.vstack([b.center, b.center + 3, b.center + 6, b.center + 9]),
        np.vstack([b.size, b.size, [[0.0, 1.0, 1.0]], b.size]),
        np.concatenate([b.yaw] * 4), frame="vehicle_lidar",
    )
    cf.gt = ObjectLabels(boxes, class_name=["car", "", "car", "car"], track_id=["1", "2", "3", "1"])
    gt = build_ground_truth([cf])
    assert gt.stats.dropped_unknown_class == 1
    assert gt.stats.dropped_bad_size == 1
    assert gt.stats.renamed_duplicate_track_ids == 1
    assert list(gt.frames["000000"].track_id) == ["1", "1#1"]


def test_duplicate_frames_rejected(scenes):
    scene = scenes.Scene("0001", 1, [])
    with pytest.raises(ValueError, match="appears twice"):
        build_ground_truth([scene.frames[0], scene.frames[0]])


def test_in_class_range_strict_and_per_class():
    boxes = Boxes3D([[50.0, 0, 0], [49.99, 0, 0], [39.9, 0, 0], [40.0, 0, 0], [10, 0, 0]], np.ones((5, 3)),
                    np.zeros(5), frame="world")
    names = ["car", "car", "pedestrian", "bicycle", "truck"]
    keep = in_class_range(boxes, names, np.zeros(3), SPD_NUSCENES_V1.class_range)
    assert keep.tolist() == [False, True, True, False, False]


def test_from_side_follows_the_boxes_through_filtering(scenes):
    scene = scenes.Scene("0001", 1, [scenes.Track("1", "car", {0: (5.0, 0.0)})])
    cf = scene.frames[0]
    b = cf.gt.boxes
    # a car 5 m ahead (roadside-only), an unknown class, a pedestrian 45 m ahead (beyond its 40 m), a car at 20 m
    boxes = Boxes3D(np.vstack([b.center, b.center + [1, 0, 0], b.center + [40, 0, 0], b.center + [15, 0, 0]]),
                    np.vstack([b.size] * 4), np.concatenate([b.yaw] * 4), frame="vehicle_lidar")
    cf.gt = ObjectLabels(boxes, class_name=["car", "", "pedestrian", "car"], track_id=["1", "2", "3", "4"],
                         from_side=["inf", "veh", "veh_inf", "veh"])
    gt = build_ground_truth([cf])
    frame = gt.frames["000000"]
    assert list(frame.track_id) == ["1", "3", "4"] and list(frame.from_side) == ["inf", "veh_inf", "veh"]
    near = gt.in_class_range(SPD_NUSCENES_V1.class_range).frames["000000"]
    assert list(near.track_id) == ["1", "4"] and list(near.from_side) == ["inf", "veh"]
    assert near.sequence_id == frame.sequence_id and near.boxes.frame == "world"
    assert len(gt.frames["000000"]) == 3  # the split's GT itself is left as it was
