"""SPDDataset: write -> read round trips, calibration chains, latency, fallbacks and errors."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from letvic.data.classes import ClassMapping
from letvic.data.latency import LatencyConvention
from letvic.data.pcd import write_pcd
from letvic.data.precision import fixed_points
from letvic.data import spd_reader
from letvic.data.spd_reader import SPDDataset
from letvic.data.spd_writer import SPDWriter
from letvic.data.structures import DatasetSplit
from letvic.errors import ConfigError, DataFormatError
from letvic.geometry.transforms import compose, invert


def _write(root, records, split=None):
    with SPDWriter(root) as w:
        for r in records:
            w.add_sequence(r)
        w.finish(split or DatasetSplit(train=[r.sequence_id for r in records]))
    return root


@pytest.fixture
def two_sequences(scene):
    return [
        scene.build(scene.Spec(offset=(-0.7, -0.14))),
        scene.build(scene.Spec(sequence_id="0002", infrastructure_sequence_id="0102", first_vehicle_id=20,
                               first_infrastructure_id=2000, num_frames=3)),
    ]


def _dump(path, obj):
    path.write_text(json.dumps(obj))


def test_round_trip(tmp_path, two_sequences):
    recs = two_sequences
    ds = SPDDataset(_write(tmp_path, recs, DatasetSplit(train=["0001"], val=["0002"])))
    assert len(ds) == 7
    assert ds.frame_ids == ["000000", "000001", "000002", "000003", "000020", "000021", "000022"]
    assert ds.sequences() == {"0001": [0, 1, 2, 3], "0002": [4, 5, 6]}
    for i, (vf, inf, pair) in enumerate(zip(recs[0].vehicle_frames, recs[0].infrastructure_frames, recs[0].pairs)):
        f = ds[i]
        assert f.vehicle.frame_id == vf.frame_id and f.vehicle.sequence_id == "0001"
        assert f.infrastructure.frame_id == inf.frame_id and f.infrastructure.sequence_id == "0101"
        np.testing.assert_array_equal(f.vehicle.points, fixed_points(vf.points))  # as written: 1e-5 m grid
        np.testing.assert_array_equal(f.infrastructure.points, fixed_points(inf.points))
        assert f.vehicle.timestamp == pytest.approx(vf.timestamp, abs=1e-6)
        assert f.infrastructure.timestamp == pytest.approx(inf.timestamp, abs=1e-6)
        assert f.latency_s == pytest.approx(0.03, abs=1e-5)
        # written to 1e-6 m (translations) and 1e-10 (rotation entries)
        np.testing.assert_allclose(f.vehicle.T_world_from_ego, vf.T_world_from_ego, rtol=0, atol=1e-6)
        np.testing.assert_allclose(f.vehicle.T_ego_from_lidar, vf.T_ego_from_lidar, rtol=0, atol=1e-6)
        np.testing.assert_allclose(f.infrastructure.T_world_from_lidar, inf.T_world_from_lidar, rtol=0, atol=1e-6)
        assert f.vehicle.intersection_loc == "yizhuang06"
        for got, want in ((f.vehicle.labels, vf.labels), (f.infrastructure.labels, inf.labels), (f.gt, pair.labels)):
            assert got.boxes.frame == want.boxes.frame
            # labels are written to 1e-6 m and 1e-9 rad (letvic.data.precision)
            np.testing.assert_allclose(got.boxes.center, want.boxes.center, rtol=0, atol=1e-6)
            np.testing.assert_allclose(got.boxes.size, want.boxes.size, rtol=0, atol=1e-6)
            np.testing.assert_allclose(got.boxes.yaw, want.boxes.yaw, rtol=0, atol=1e-9)
            assert list(got.track_id) == list(want.track_id) and list(got.token) == list(want.token)
            assert list(got.spd_type) == ["Car", "Pedestrian", "Cyclist"]
            assert list(got.class_name) == ["car", "pedestrian", "bicycle"]
        assert list(f.gt.from_side) == ["veh_inf"] * 3
        assert list(f.gt.veh_track_id) == list(pair.labels.veh_track_id)
        assert list(f.gt.inf_track_id) == list(pair.labels.inf_track_id)
        assert f.system_error_offset == (-0.7, -0.14)
        # the GT moved through the infrastructure pose lands on the infrastructure labels, up to the offset
        T = f.T_veh_from_inf.copy()
        T[:2, 3] -= (-0.7, -0.14)
        moved = f.infrastructure.labels.transform(T, "vehicle_lidar")
        # two labels and three poses, each written to 1e-6 m: a few micrometres apart at most
        np.testing.assert_allclose(moved.boxes.center, f.gt.boxes.center, rtol=0, atol=5e-6)
    assert ds.stats.missing_infrastructure_frames == 0


def test_vehicle_and_infrastructure_chains_hand_computed(tmp_path, scene):
    root = _write(tmp_path, [scene.build(scene.Spec(num_frames=1, offset=(0.5, -0.25)))])
    # lidar -> novatel: +1 m along x; novatel -> world: 90 degrees about z then (10, 20, 0)
    _dump(root / "vehicle-side/calib/lidar_to_novatel/000000.json",
          {"transform": {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "translation": [[1.0], [0.0], [0.0]]}})
    _dump(root / "vehicle-side/calib/novatel_to_world/000000.json",
          {"rotation": [[0, -1, 0], [1, 0, 0], [0, 0, 1]], "translation": [10.0, 20.0, 0.0]})  # flat
    _dump(root / "infrastructure-side/calib/virtuallidar_to_world/001000.json",
          {"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "translation": [[10.0], [30.0], [2.0]]})
    f = SPDDataset(root)[0]
    # the LiDAR origin: novatel (1, 0, 0) -> world (10, 21, 0)
    np.testing.assert_allclose(f.vehicle.T_world_from_lidar @ [0, 0, 0, 1], [10, 21, 0, 1], atol=1e-12)
    # the infrastructure origin: world (10, 30, 2) -> novatel R^T (0, 10, 2) = (10, 0, 2) -> lidar (9, 0, 2),
    # plus the offset (0.5, -0.25)
    np.testing.assert_allclose(f.T_veh_from_inf @ [0, 0, 0, 1], [9.5, -0.25, 2, 1], atol=1e-12)
    # the infrastructure x axis is world x, which is the vehicle's -y
    np.testing.assert_allclose(f.T_veh_from_inf[:3, 0], [0, -1, 0], atol=1e-12)


def test_reorthonormalises_infrastructure_rotation(tmp_path, scene):
    root = _write(tmp_path, [scene.build(scene.Spec(num_frames=1))])
    _dump(root / "infrastructure-side/calib/virtuallidar_to_world/001000.json",
          {"rotation": [[1.001, 0.002, 0], [0, 0.999, 0], [0, 0, 1.0]], "translation": [[0], [0], [0]]})
    R = SPDDataset(root)[0].infrastructure.T_world_from_lidar[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_latency_letvic_and_dair(tmp_path, two_sequences):
    root = _write(tmp_path, two_sequences)
    sync = SPDDataset(root)
    for conv in LatencyConvention:
        ds = SPDDataset(root, latency_frames=1, latency_convention=conv)
        assert [e.infrastructure_frame for e in ds.entries[:4]] == [None, "001000", "001001", "001002"]
        assert ds.stats.latency_before_start == 2  # the first entry of each sequence
        f0, f2 = ds[0], ds[2]
        assert f0.infrastructure is None and f0.T_veh_from_inf is None and f0.latency_s == 0.0
        assert f2.infrastructure.frame_id == "001001" and f2.latency_frames == 1
        assert f2.latency_s == pytest.approx(0.13, abs=1e-5)  # 100 ms of delay plus the 30 ms lag
        # GT stays at vehicle time
        np.testing.assert_allclose(f2.gt.boxes.center, sync[2].gt.boxes.center)
        # T_veh_from_inf is computed for the frame actually used
        expected = invert(f2.vehicle.T_world_from_lidar) @ f2.infrastructure.T_world_from_lidar
        expected[:2, 3] += (-0.7, -0.14)
        np.testing.assert_allclose(f2.T_veh_from_inf, expected, atol=1e-12)
    ds = SPDDataset(root, latency_ms=200)
    assert [e.infrastructure_frame for e in ds.entries[:4]] == [None, None, "001000", "001001"]
    assert ds[3].latency_s == pytest.approx(0.23, abs=1e-5)
    assert ds.stats.latency_rounded == 0
    rounded = SPDDataset(root, latency_ms=150)  # 1.5 frames of 100 ms: the longer delay, with a warning
    assert [e.infrastructure_frame for e in rounded.entries[:4]] == [None, None, "001000", "001001"]
    assert rounded.stats.latency_rounded >= 1


def test_latency_arguments_are_checked(tmp_path, two_sequences):
    root = _write(tmp_path, two_sequences)
    with pytest.raises(ConfigError):
        SPDDataset(root, latency_frames=1, latency_ms=100)
    with pytest.raises(ConfigError):
        SPDDataset(root, latency_frames=-1)


def test_missing_infrastructure_frame_and_file(tmp_path, scene, caplog):
    rec = scene.build(scene.Spec(drop_infrastructure=(1,)))
    root = _write(tmp_path, [rec])
    (root / "infrastructure-side/velodyne/001003.pcd").unlink()
    with caplog.at_level(logging.WARNING, logger="letvic.data"):
        ds = SPDDataset(root)
        frames = [ds[i] for i in range(4)] + [ds[3]]
    assert frames[1].infrastructure is None and frames[1].T_veh_from_inf is None
    assert frames[3].infrastructure is None
    assert frames[0].infrastructure is not None and frames[2].infrastructure is not None
    assert len(frames[1].gt) == 3  # GT is still there
    assert ds.stats.missing_infrastructure_frames == 1
    assert ds.stats.missing_infrastructure_files == 1  # read twice, counted once
    assert sum("001003.pcd" in r.message for r in caplog.records) == 1


def test_nan_points_counted(tmp_path, scene):
    rec = scene.build(scene.Spec(num_frames=1))
    rec.vehicle_frames[0].points[[0, 5], 1] = np.nan
    ds = SPDDataset(_write(tmp_path, [rec]))
    f = ds[0]
    assert f.vehicle.points.shape == (48, 4) and np.isfinite(f.vehicle.points).all()
    assert ds.stats.nan_points == 2


def test_load_points_false(tmp_path, two_sequences):
    ds = SPDDataset(_write(tmp_path, two_sequences))
    full, light = ds.get(1), ds.get(1, load_points=False)
    assert light.vehicle.points.shape == (0, 4) and light.infrastructure.points.shape == (0, 4)
    np.testing.assert_allclose(light.T_veh_from_inf, full.T_veh_from_inf)
    np.testing.assert_allclose(light.gt.boxes.center, full.gt.boxes.center)
    np.testing.assert_allclose(light.gt.boxes.velocity, full.gt.boxes.velocity)
    assert light.latency_s == full.latency_s


def test_label_and_calibration_files_parsed_once(tmp_path, two_sequences, monkeypatch):
    ds = SPDDataset(_write(tmp_path, two_sequences))
    first = ds.get(1)
    reads, calibs = [], []
    parse = ds._read_labels
    monkeypatch.setattr(ds, "_read_labels", lambda *a, **k: reads.append(a[0]) or parse(*a, **k))
    read_calibration = spd_reader.read_calibration
    monkeypatch.setattr(spd_reader, "read_calibration",
                        lambda path, kind: calibs.append(path) or read_calibration(path, kind))
    again = ds.get(1)
    assert reads == [] and calibs == []  # every label and calibration file of frame 1 came from the cache
    np.testing.assert_array_equal(again.gt.boxes.center, first.gt.boxes.center)
    np.testing.assert_array_equal(again.vehicle.labels.boxes.center, first.vehicle.labels.boxes.center)
    with pytest.raises(ValueError, match="read-only"):  # shared by every read of the file
        again.gt.boxes.center[0, 0] = 1.0
    again.vehicle.T_world_from_ego[0, 3] += 5.0  # a copy: the next read is unchanged
    np.testing.assert_array_equal(ds.get(1).vehicle.T_world_from_ego, first.vehicle.T_world_from_ego)
    ds.get(0)
    assert reads and calibs  # another frame's files are parsed


def test_velocity_from_track_ids(tmp_path, scene):
    spec = scene.Spec(object_speed=2.0)
    rec = scene.build(spec)
    # object 3 is only labelled in frame 0: its velocity must be zero
    for pair in rec.pairs[1:]:
        pair.labels.track_id[2] = f"{777 + int(pair.vehicle_frame_id):06d}"
    ds = SPDDataset(_write(tmp_path, [rec]))
    for i in range(4):
        gt = ds[i].gt
        T = ds[i].vehicle.T_world_from_lidar
        v_world = np.concatenate([gt.boxes.velocity, np.zeros((3, 1))], axis=1) @ T[:3, :3].T
        np.testing.assert_allclose(v_world[:2, :2], [[0, 2.0], [0, 2.0]], atol=1e-4)  # central / one-sided
        np.testing.assert_allclose(gt.boxes.velocity[2], [0.0, 0.0])


def test_zero_size_and_unmapped_boxes_dropped(tmp_path, scene):
    root = _write(tmp_path, [scene.build(scene.Spec(num_frames=1))])
    path = root / "cooperative/label/000000.json"
    objs = json.loads(path.read_text())
    objs[0]["3d_dimensions"]["w"] = 0.0
    objs[1]["type"] = "Tram"
    _dump(path, objs)
    ds = SPDDataset(root)
    gt = ds[0].gt
    assert list(gt.spd_type) == ["Cyclist"] and gt.boxes.frame == "vehicle_lidar"
    assert ds.stats.zero_size_boxes == 1 and ds.stats.unmapped_types == 1
    # a custom mapping that drops cyclists
    ds = SPDDataset(root, class_mapping=ClassMapping(type_to_class={"Car": "car"}, classes=("car",)))
    assert len(ds[0].gt) == 0 and ds.stats.unmapped_types >= 2


@pytest.mark.parametrize("edit, why", [
    (lambda o: o["3d_dimensions"].update(l=45.0), "(l, w, h) = (45"),  # longer than any road object
    (lambda o: o["3d_dimensions"].update(w=1e9), "1e+09"),
    (lambda o: o["3d_dimensions"].update(h=12.0), "12) m"),
    (lambda o: o["3d_location"].update(x=-2500.0), "-2500"),  # beyond any sensor's range
    (lambda o: o["3d_location"].update(y=1e30), "1e+30"),
    (lambda o: o["3d_location"].update(z=150.0), "150) m"),
])
def test_implausible_boxes_dropped_and_counted(tmp_path, scene, caplog, edit, why):
    root = _write(tmp_path, [scene.build(scene.Spec(num_frames=2))])
    for frame in ("000000", "000001"):
        path = root / "cooperative/label" / f"{frame}.json"
        objs = json.loads(path.read_text())
        edit(objs[1])
        _dump(path, objs)
    with caplog.at_level(logging.WARNING, logger="letvic.data"):
        ds = SPDDataset(root)
        gts = [ds[0].gt, ds[1].gt, ds[0].gt]
    assert [len(g) for g in gts] == [2, 2, 2] and list(gts[0].spd_type) == ["Car", "Cyclist"]
    assert ds.stats.implausible_boxes == 2  # one per file, each file once
    assert ds.stats.zero_size_boxes == 0 and ds.stats.unmapped_types == 0
    lines = [r.getMessage() for r in caplog.records if "stats.implausible_boxes" in r.getMessage()]
    assert len(lines) == 1 and "000000.json" in lines[0] and "[1]" in lines[0] and why in lines[0], lines


def test_plausible_extremes_are_kept(tmp_path, scene):
    root = _write(tmp_path, [scene.build(scene.Spec(num_frames=1))])
    path = root / "cooperative/label/000000.json"
    objs = json.loads(path.read_text())
    objs[0]["3d_dimensions"].update(l=30.0, w=3.0, h=10.0)  # the bounds themselves
    objs[0]["3d_location"].update(x=-999.0, y=1000.0, z=-100.0)
    _dump(path, objs)
    ds = SPDDataset(root)
    assert len(ds[0].gt) == 3 and ds.stats.implausible_boxes == 0


def test_intensity_out_of_range_clipped_and_counted(tmp_path, scene, caplog):
    rec = scene.build(scene.Spec(num_frames=1))
    pts = rec.vehicle_frames[0].points
    pts[:, 3] = 100.0
    pts[2, 3], pts[4, 3], pts[6, 3] = 300.0, -5.0, np.nan
    with caplog.at_level(logging.WARNING, logger="letvic.data"):
        ds = SPDDataset(_write(tmp_path, [rec]))
        f = ds[0]
        ds[0]
    got = f.vehicle.points[:, 3]
    assert f.vehicle.points.shape == (49, 4) and got.min() == 0.0 and got.max() == 255.0
    assert ds.stats.intensity_out_of_range == 2 and ds.stats.nan_points == 1
    assert sum("intensities outside 0-255" in r.getMessage() and "000000.pcd" in r.getMessage()
               for r in caplog.records) == 1


def test_vehicle_file_errors_name_the_file(tmp_path, scene):
    root = _write(tmp_path, [scene.build(scene.Spec(num_frames=2))])
    pcd = root / "vehicle-side/velodyne/000000.pcd"
    pcd.write_bytes(pcd.read_bytes()[:-100])
    ds = SPDDataset(root)
    with pytest.raises(DataFormatError, match="000000.pcd"):
        ds[0]
    (root / "vehicle-side/label/lidar/000001.json").write_text("[{\"type\": ")
    with pytest.raises(DataFormatError, match=r"label/lidar/000001.json: malformed JSON"):
        ds[1]
    (root / "vehicle-side/calib/novatel_to_world/000001.json").unlink()
    with pytest.raises(DataFormatError, match="novatel_to_world/000001.json"):  # a new dataset: ds parsed it already
        SPDDataset(root).get(1, load_points=False)


def test_label_field_errors(tmp_path, scene):
    root = _write(tmp_path, [scene.build(scene.Spec(num_frames=1))])
    path = root / "cooperative/label/000000.json"
    objs = json.loads(path.read_text())
    del objs[1]["3d_location"]["z"]
    _dump(path, objs)
    with pytest.raises(DataFormatError) as err:
        SPDDataset(root)[0]
    assert err.value.field == "[1].3d_location.z"


def test_data_info_errors(tmp_path, two_sequences):
    root = _write(tmp_path, two_sequences)
    info = root / "vehicle-side/data_info.json"
    rows = json.loads(info.read_text())
    del rows[2]["calib_novatel_to_world_path"]
    _dump(info, rows)
    with pytest.raises(DataFormatError) as err:
        SPDDataset(root)
    assert err.value.field == "[2].calib_novatel_to_world_path" and "vehicle-side/data_info.json" in str(err.value)
    info.write_text("{not json")
    with pytest.raises(DataFormatError, match="malformed JSON"):
        SPDDataset(root)
    with pytest.raises(DataFormatError, match="not a folder"):
        SPDDataset(tmp_path / "nowhere")


def test_cooperative_entry_with_unknown_vehicle_frame(tmp_path, two_sequences):
    root = _write(tmp_path, two_sequences)
    info = root / "cooperative/data_info.json"
    rows = json.loads(info.read_text())
    rows[0]["vehicle_frame"] = "999999"
    _dump(info, rows)
    with pytest.raises(DataFormatError) as err:
        SPDDataset(root)
    assert err.value.field == "[0].vehicle_frame"


def test_split_and_clip(tmp_path, two_sequences):
    root = _write(tmp_path, two_sequences, DatasetSplit(train=["0002"], val=["0001"]))
    train = SPDDataset(root, split="train")
    assert train.frame_ids == ["000020", "000021", "000022"]
    clip = SPDDataset(root, split="val").clip("0001", 1, 2, load_points=False)
    assert clip.sequence_id == "0001" and [f.frame_id for f in clip.frames] == ["000001", "000002"]
    with pytest.raises(IndexError):
        train.clip("0002", 2, 5)
    with pytest.raises(KeyError):
        train.clip("0001")
    with pytest.raises(ConfigError):
        SPDDataset(root, split="testing")
    (root / "cooperative-split-data-spd.json").rename(root / "elsewhere.json")
    with pytest.raises(DataFormatError, match="cooperative-split-data-spd.json"):
        SPDDataset(root, split="val")
    assert len(SPDDataset(root, split="val", split_file=root / "elsewhere.json")) == 4
    assert len(SPDDataset(root)) == 7  # no split: every entry


def test_paths_with_side_prefix(tmp_path, two_sequences):
    root = _write(tmp_path, two_sequences)
    info = root / "vehicle-side/data_info.json"
    rows = json.loads(info.read_text())
    for r in rows:
        r["pointcloud_path"] = "vehicle-side/" + r["pointcloud_path"]
    _dump(info, rows)
    assert SPDDataset(root)[0].vehicle.points.shape == (50, 4)


def test_ascii_pcd_on_disk_is_read(tmp_path, scene):
    rec = scene.build(scene.Spec(num_frames=1))
    root = _write(tmp_path, [rec])
    write_pcd(root / "vehicle-side/velodyne/000000.pcd", rec.vehicle_frames[0].points, "ascii")
    np.testing.assert_allclose(SPDDataset(root)[0].vehicle.points, rec.vehicle_frames[0].points, atol=1e-4)


def test_world_pose_composition_matches_structures(tmp_path, two_sequences):
    f = SPDDataset(_write(tmp_path, two_sequences))[5]
    np.testing.assert_allclose(f.vehicle.T_world_from_lidar,
                               compose(f.vehicle.T_world_from_ego, f.vehicle.T_ego_from_lidar))
