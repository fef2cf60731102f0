"""SPDWriter: the on-disk layout, the data_info keys, and raw round trips of what it writes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from letvic.data.pcd import read_pcd
from letvic.data.precision import fixed_points
from letvic.data.spd_calib import CalibKind, read_calibration
from letvic.data.spd_writer import SPDWriter, timestamp_to_spd
from letvic.data.structures import DatasetSplit

VEHICLE_KEYS = {
    "image_path", "pointcloud_path", "calib_camera_intrinsic_path", "calib_lidar_to_camera_path",
    "calib_lidar_to_novatel_path", "calib_novatel_to_world_path", "label_camera_std_path",
    "label_lidar_std_path", "intersection_loc", "image_timestamp", "pointcloud_timestamp", "frame_id",
    "start_frame_id", "end_frame_id", "num_frames", "sequence_id",
}
INFRA_KEYS = {
    "image_path", "pointcloud_path", "calib_camera_intrinsic_path", "calib_virtuallidar_to_camera_path",
    "calib_virtuallidar_to_world_path", "label_camera_std_path", "label_lidar_std_path", "intersection_loc",
    "camera_ip", "camera_id", "lidar_id", "image_timestamp", "pointcloud_timestamp", "frame_id",
    "valid_frames_splits", "num_frames", "sequence_id",
}
COOP_KEYS = {"vehicle_frame", "infrastructure_frame", "vehicle_sequence", "infrastructure_sequence",
             "system_error_offset"}


def _load(path):
    return json.loads(path.read_text())


def test_layout_and_keys(tmp_path, scene):
    rec = scene.build(scene.Spec(offset=(-0.7, -0.14), drop_infrastructure=(2,)))
    with SPDWriter(tmp_path, pcd_encoding="binary_compressed") as w:
        w.add_sequence(rec)
        w.finish(DatasetSplit(train=[rec.sequence_id]))
    for rel in ["vehicle-side/velodyne/000000.pcd", "vehicle-side/calib/lidar_to_novatel/000000.json",
                "vehicle-side/calib/novatel_to_world/000003.json", "vehicle-side/label/lidar/000001.json",
                "infrastructure-side/velodyne/001000.pcd",
                "infrastructure-side/calib/virtuallidar_to_world/001003.json",
                "infrastructure-side/label/virtuallidar/001001.json", "cooperative/label/000002.json",
                "vehicle-side/data_info.json", "infrastructure-side/data_info.json",
                "cooperative/data_info.json", "cooperative-split-data-spd.json"]:
        assert (tmp_path / rel).is_file(), rel
    assert not (tmp_path / "infrastructure-side/velodyne/001002.pcd").exists()

    veh = _load(tmp_path / "vehicle-side/data_info.json")
    inf = _load(tmp_path / "infrastructure-side/data_info.json")
    coop = _load(tmp_path / "cooperative/data_info.json")
    assert [set(r) for r in veh] == [VEHICLE_KEYS] * 4
    assert [set(r) for r in inf] == [INFRA_KEYS] * 3
    assert [set(r) for r in coop] == [COOP_KEYS] * 4
    assert veh[0]["pointcloud_timestamp"] == "1626155123881356" and veh[0]["start_frame_id"] == "000000"
    assert veh[0]["end_frame_id"] == "000003" and veh[0]["num_frames"] == "4"
    assert inf[0]["valid_frames_splits"] == [{"start_frame_id": "001000", "end_frame_id": "001001"},
                                             {"start_frame_id": "001003", "end_frame_id": "001003"}]
    assert coop[2]["infrastructure_frame"] == "001002"  # the dropped frame is still referenced
    assert coop[0]["system_error_offset"] == {"delta_x": -0.7, "delta_y": -0.14}

    split = _load(tmp_path / "cooperative-split-data-spd.json")
    assert split["batch_split"] == {"train": ["0001"], "val": [], "test": []}
    assert split["cooperative_split"]["train"] == ["000000", "000001", "000002", "000003"]
    assert split["infrastructure_split"]["train"] == ["001000", "001001", "001003"]


def test_raw_round_trip(tmp_path, scene):
    rec = scene.build()
    w = SPDWriter(tmp_path)
    w.add_sequence(rec)
    w.finish(DatasetSplit(val=["0001"]))
    v = rec.vehicle_frames[1]
    # written at the fixed precision of letvic.data.precision: points on a 1e-5 m grid, translations to
    # 1e-6 m, rotation entries to 1e-10, box centres to 1e-6 m
    np.testing.assert_array_equal(read_pcd(tmp_path / "vehicle-side/velodyne/000001.pcd"), fixed_points(v.points))
    np.testing.assert_allclose(read_calibration(tmp_path / "vehicle-side/calib/lidar_to_novatel/000001.json",
                                                CalibKind.LIDAR_TO_NOVATEL), v.T_ego_from_lidar, rtol=0, atol=1e-6)
    np.testing.assert_allclose(read_calibration(tmp_path / "vehicle-side/calib/novatel_to_world/000001.json",
                                                CalibKind.NOVATEL_TO_WORLD), v.T_world_from_ego, rtol=0, atol=1e-6)
    label = _load(tmp_path / "vehicle-side/label/lidar/000001.json")
    assert len(label) == 3 and label[0]["type"] == "Car" and label[0]["track_id"] == "000001"
    assert label[0]["3d_dimensions"] == {"h": 1.6, "w": 1.9, "l": 4.5}
    np.testing.assert_allclose([label[0]["3d_location"][k] for k in "xyz"], v.labels.boxes.center[0], rtol=0, atol=1e-6)
    coop = _load(tmp_path / "cooperative/label/000001.json")
    assert coop[1]["from_side"] == "veh_inf" and coop[1]["veh_track_id"] == "000002"
    assert coop[1]["inf_track_id"] == "000502" and coop[1]["inf_token"] == "inf-1-1"
    assert coop[1]["veh_token"] == "veh-1-1" and coop[1]["inf_frame_id"] == "001001"
    assert coop[1]["inf_pointcloud_timestamp"] == timestamp_to_spd(rec.infrastructure_frames[1].timestamp)


def test_world_labels_are_moved_into_the_lidar_frame(tmp_path, scene):
    rec = scene.build()
    v = rec.vehicle_frames[0]
    v.labels = v.labels.transform(v.T_world_from_lidar, "world")
    with SPDWriter(tmp_path) as w:
        w.add_sequence(rec)
    label = _load(tmp_path / "vehicle-side/label/lidar/000000.json")
    expected = scene.build().vehicle_frames[0].labels.boxes.center[2]
    np.testing.assert_allclose([label[2]["3d_location"][k] for k in "xyz"], expected, rtol=0, atol=1e-6)


def test_context_manager_does_not_finish_on_error(tmp_path, scene):
    with pytest.raises(RuntimeError):
        with SPDWriter(tmp_path) as w:
            w.add_sequence(scene.build())
            raise RuntimeError("boom")
    assert (tmp_path / "vehicle-side/velodyne/000000.pcd").is_file()  # streamed already
    assert not (tmp_path / "cooperative/data_info.json").exists()
    assert not (tmp_path / "cooperative-split-data-spd.json").exists()


def test_rejects_bad_input(tmp_path, scene):
    w = SPDWriter(tmp_path)
    w.add_sequence(scene.build())
    with pytest.raises(ValueError, match="already added"):
        w.add_sequence(scene.build())
    with pytest.raises(ValueError, match="already written"):
        w.add_sequence(scene.build(scene.Spec(sequence_id="0002")))
    with pytest.raises(ValueError, match="not added"):
        w.finish(DatasetSplit(test=["0009"]))
    with pytest.raises(ValueError, match="encoding"):
        SPDWriter(tmp_path / "x", pcd_encoding="zip")
