"""Labels: the min-points rule, occlusion behind a bus, the cooperative union, calibration error."""

from __future__ import annotations

import dataclasses

import numpy as np

from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import compose, invert, make_transform, rotation_z, transform_points
from letvic.sim.config import LidarConfig, SimConfig
from letvic.sim.labels import (CalibrationError, TrackIdBook, cooperative_labels, occluded_state, side_labels,
                               system_error_offset)
from letvic.sim.lidar import RayGrid, cast


def _boxes(centers, sizes, frame="vehicle_lidar"):
    c = np.asarray(centers, dtype=float).reshape(-1, 3)
    return Boxes3D(c, np.asarray(sizes, dtype=float).reshape(-1, 3), np.zeros(len(c)), None, frame)


def _side(boxes, uid, points, min_points=5, book=None, side="veh"):
    n = len(boxes)
    return side_labels(boxes, np.asarray(uid), np.array(["Car"] * n, dtype=object), np.asarray(points),
                       np.asarray(points) + 10, np.zeros(n, dtype=bool), min_points, book or TrackIdBook(), side,
                       "000001")


def test_labels_only_with_enough_points():
    boxes = _boxes(np.zeros((4, 3)), np.ones((4, 3)))
    obs = _side(boxes, [10, 11, 12, 13], [0, 4, 5, 300], min_points=5)
    assert obs.uid.tolist() == [12, 13]
    assert len(obs.labels) == 2
    assert obs.labels.class_name.tolist() == ["car", "car"]
    obs = _side(boxes, [10, 11, 12, 13], [0, 4, 5, 300], min_points=1)
    assert obs.uid.tolist() == [11, 12, 13]


def test_track_ids_are_stable_per_uid():
    book = TrackIdBook()
    a = _side(_boxes(np.zeros((2, 3)), np.ones((2, 3))), [7, 9], [10, 10], book=book)
    b = _side(_boxes(np.zeros((2, 3)), np.ones((2, 3))), [9, 3], [10, 10], book=book)
    assert a.labels.track_id[1] == b.labels.track_id[0]
    assert len({*a.labels.track_id, *b.labels.track_id}) == 3


def test_occluded_state_levels():
    assert occluded_state(np.array([1.0, 0.8, 0.6, 0.3, 0.05])).tolist() == [0, 0, 1, 2, 3]


def test_cooperative_labels_are_the_union():
    truth = _boxes([[5, 0, 0], [10, 0, 0], [15, 0, 0], [20, 0, 0], [25, 0, 0]], np.ones((5, 3)))
    uid = np.array([0, 1, 2, 3, 4])  # 0 is the ego car
    types = np.array(["Car"] * 5, dtype=object)
    veh = _side(truth.select(np.array([1, 2])), [1, 2], [50, 50], book=TrackIdBook(100))
    inf = _side(truth.select(np.array([0, 2, 3])), [0, 2, 3], [50, 50, 50], book=TrackIdBook(500), side="inf")
    coop = cooperative_labels(truth, uid, types, veh, inf, exclude_uid=0, book=TrackIdBook(), frame_id="000001")
    assert len(coop) == 3  # {1, 2} | {2, 3}; the ego (0) and the unseen actor (4) are not labelled
    assert coop.from_side.tolist() == ["veh", "veh_inf", "inf"]
    assert coop.veh_track_id.tolist() == ["000100", "000101", "-1"]
    assert coop.inf_track_id.tolist() == ["-1", "000501", "000502"]
    assert np.allclose(coop.boxes.center[:, 0], [10, 15, 20])
    assert len(set(coop.track_id)) == 3
    coop_v = cooperative_labels(truth, uid, types, veh, None, exclude_uid=0, book=TrackIdBook(), frame_id="000001")
    assert coop_v.from_side.tolist() == ["veh", "veh"]


def test_actor_behind_a_bus_is_labelled_only_by_the_infrastructure():
    """A car hidden from the vehicle by a bus gets no vehicle points; the pole LiDAR sees and labels it."""
    veh_grid = RayGrid.build(LidarConfig(range_noise_m=0.0, dropout=0.0))
    inf_cfg = SimConfig().infrastructure_lidar
    inf_grid = RayGrid.build(dataclasses.replace(inf_cfg, range_noise_m=0.0, dropout=0.0))
    # site frame: ground z = 0; vehicle LiDAR at (0, 0, 1.9) looking +x; bus at x = 12, car at x = 22
    site = Boxes3D(np.array([[12.0, 0.0, 1.6], [22.0, 0.0, 0.75]]), np.array([[12.0, 2.55, 3.2], [4.5, 1.85, 1.5]]),
                   np.array([np.pi / 2, np.pi / 2]), None, "site")
    # the pole stands 25 m to the side at 6 m, looking at the car
    T_site_from_veh = make_transform(np.eye(3), [0.0, 0.0, 1.9])
    T_site_from_inf = make_transform(rotation_z(-np.pi / 2), [22.0, 25.0, inf_cfg.height_m])
    results = {}
    for name, grid, T in (("veh", veh_grid, T_site_from_veh), ("inf", inf_grid, T_site_from_inf)):
        level = site.transform(invert(T), "level")
        no_cyl = (np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
        sweep = cast(grid, level.center, level.size, level.yaw, np.full(2, 0.5), *no_cyl, rng=np.random.default_rng(0))
        results[name] = (sweep, level)
    veh_sweep, veh_boxes = results["veh"]
    inf_sweep, inf_boxes = results["inf"]
    assert veh_sweep.box_points[0] > 100  # the bus
    assert veh_sweep.box_points[1] == 0  # the car behind it
    assert veh_sweep.box_unoccluded[1] > 50  # ... which would be visible without the bus
    assert inf_sweep.box_points[1] >= 5
    uid = np.array([1, 2])
    types = np.array(["Bus", "Car"], dtype=object)
    veh = side_labels(veh_boxes, uid, types, veh_sweep.box_points, veh_sweep.box_unoccluded, np.zeros(2, bool), 5,
                      TrackIdBook(), "veh", "000000")
    inf = side_labels(inf_boxes, uid, types, inf_sweep.box_points, inf_sweep.box_unoccluded, np.zeros(2, bool), 5,
                      TrackIdBook(), "inf", "010000")
    assert veh.uid.tolist() == [1]
    assert 2 in inf.uid.tolist()
    coop = cooperative_labels(veh_boxes, uid, types, veh, inf, exclude_uid=-1, book=TrackIdBook(), frame_id="000000")
    car = coop.spd_type.tolist().index("Car")
    assert coop.from_side[car] == "inf"


def test_calibration_error_zero_is_exact_and_offset_corrects_it():
    T_inf = make_transform(rotation_z(0.7), [100.0, 50.0, 6.0])
    assert np.allclose(CalibrationError(0.0, np.zeros(2)).apply(T_inf), T_inf)
    err = CalibrationError.draw(np.random.default_rng(1), 1.0, 0.5)
    assert 0.3 <= np.linalg.norm(err.translation_m) <= 1.0
    written = err.apply(T_inf)
    T_veh = make_transform(rotation_z(-0.3), [80.0, 40.0, 1.9])
    ref = np.array([[20.0, 0.0, -6.0]])
    dx, dy = system_error_offset(T_veh, T_veh, T_inf, written, ref[0], 1.0, np.zeros(2))
    p_written = transform_points(compose(invert(T_veh), written), ref)[0]
    p_true = transform_points(compose(invert(T_veh), T_inf), ref)[0]
    assert np.linalg.norm(p_written[:2] - p_true[:2]) > 0.2  # the error is visible
    assert np.allclose(p_written[:2] + [dx, dy], p_true[:2], atol=1e-9)  # fraction 1 removes it at ref
    half = system_error_offset(T_veh, T_veh, T_inf, written, ref[0], 0.5, np.zeros(2))
    assert np.allclose(half, [dx / 2, dy / 2])
