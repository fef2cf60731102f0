"""V2XSimDataset on the bundled V2X-Sim 2.0 fixture: frames, poses, GT rule, latency, fallbacks, errors."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from letvic.data.formats import DataFormat, detect_format, open_dataset
from letvic.data.latency import LatencyConvention, PairingStatus
from letvic.data.v2xsim_reader import FieldOfView, GTValidity, V2XSimDataset, letvic_split_of
from letvic.errors import ConfigError, DataFormatError
from letvic.geometry.transforms import compose, invert

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "tests/fixtures/v2xsim_mini"
TABLES = "v2.0-mini"


@pytest.fixture(scope="module")
def ds() -> V2XSimDataset:
    return V2XSimDataset(FIXTURE)


@pytest.fixture
def copy(tmp_path) -> Path:
    root = tmp_path / "v2xsim"
    shutil.copytree(FIXTURE, root)
    return root


def test_detected_and_opened_as_v2xsim():
    assert detect_format(FIXTURE) is DataFormat.V2XSIM
    assert detect_format(REPO / "tests/fixtures/spd_mini") is DataFormat.SPD
    assert isinstance(open_dataset(FIXTURE), V2XSimDataset)


def test_frame_count_sequences_and_split(ds):
    assert len(ds) == 7 and list(ds.sequences()) == ["scene_1", "scene_5"]
    assert [len(v) for v in ds.sequences().values()] == [4, 3]
    assert len(V2XSimDataset(FIXTURE, split="train")) == 4 and len(V2XSimDataset(FIXTURE, split="val")) == 3
    assert len(V2XSimDataset(FIXTURE, split="test")) == 0
    # LET-VIC's generate_split_data: 50 / 20 / 30 of scenes 1..100
    splits = [letvic_split_of(n) for n in range(1, 101)]
    assert (splits.count("train"), splits.count("val"), splits.count("test")) == (50, 20, 30)
    assert [letvic_split_of(n) for n in (1, 4, 5, 6, 7, 9, 10)] == ["train", "train", "val", "val", "test", "test",
                                                                     "train"]


def test_split_file_overrides_the_rule(tmp_path):
    split = tmp_path / "split.json"
    split.write_text(json.dumps({"batch_split": {"train": ["scene_5"], "val": [], "test": ["scene_1"]}}))
    assert list(V2XSimDataset(FIXTURE, split="train", split_file=split).sequences()) == ["scene_5"]
    split.write_text(json.dumps({"batch_split": {"train": []}}))
    with pytest.raises(DataFormatError, match="batch_split.val"):
        V2XSimDataset(FIXTURE, split="val", split_file=split)
    split.write_text(json.dumps({"batch_split": {"train": ["scene_5", "scene_77"]}}))  # issue 18: no such scene
    with pytest.raises(DataFormatError, match=r"split\.json, field 'batch_split\.train': names scene\(s\) \['scene_77'\]"):
        V2XSimDataset(FIXTURE, split="train", split_file=split)


def test_pose_chain_and_timestamps(ds, load_script):
    fixture = load_script("scripts/make_v2xsim_fixture.py")
    f = ds[1]  # scene_1, sample 1: the vehicle has moved 1.6 m along world x
    np.testing.assert_allclose(f.vehicle.T_ego_from_lidar, fixture.T_EGO_FROM_LIDAR_VEH, atol=1e-9)
    np.testing.assert_allclose(f.vehicle.T_world_from_ego[:3, 3], [fixture.VEHICLE_SPEED * fixture.DT, 0, 0], atol=1e-6)
    np.testing.assert_allclose(f.vehicle.T_world_from_lidar,
                               compose(f.vehicle.T_world_from_ego, fixture.T_EGO_FROM_LIDAR_VEH), atol=1e-9)
    np.testing.assert_allclose(f.infrastructure.T_ego_from_lidar, fixture.T_EGO_FROM_LIDAR_RSU, atol=1e-9)
    np.testing.assert_allclose(f.T_veh_from_inf, invert(f.vehicle.T_world_from_lidar) @ f.infrastructure.T_world_from_lidar,
                               atol=1e-12)
    assert f.vehicle.timestamp - ds[0].vehicle.timestamp == pytest.approx(0.2)  # raw counters, 5 Hz
    assert f.latency_s == 0.0 and f.system_error_offset == (0.0, 0.0)
    assert f.vehicle.points.shape[1] == 4 and f.vehicle.points.dtype == np.float32


def test_a_box_transformed_between_agents(ds):
    f = ds[0]
    gt = f.gt
    both = [i for i, s in enumerate(gt.from_side) if s == "veh_inf"]
    assert {gt.spd_type[i] for i in both} == {"vehicle.car", "movable_object.trafficcone"}
    inf_labels = f.infrastructure.labels
    for i in both:
        j = list(inf_labels.track_id).index(gt.inf_track_id[i])
        moved = gt.boxes.select([i]).transform(f.T_inf_from_veh, "infrastructure_lidar")
        np.testing.assert_allclose(moved.center, inf_labels.boxes.center[[j]], atol=1e-9)
        assert moved.yaw[0] == pytest.approx(inf_labels.boxes.yaw[j], abs=1e-9)
        np.testing.assert_allclose(moved.size, inf_labels.boxes.size[[j]])
    # the roadside LiDAR sits 5.6 m up: a box on the ground is ~5 m below it
    assert (inf_labels.boxes.center[:, 2] < -4.0).all()


def test_ground_truth_rule_classes_and_velocity(ds):
    f = ds[0]
    sides = dict(zip(f.gt.spd_type, f.gt.from_side))
    assert sides == {"vehicle.car": "veh_inf", "human.pedestrian.adult": "inf", "vehicle.motorcycle": "veh",
                     "movable_object.trafficcone": "veh_inf"}  # the truck behind is outside both views
    assert sorted(f.gt.class_name) == ["bicycle", "car", "pedestrian", "traffic_cone"]
    assert "vehicle.truck" in set(f.vehicle.labels.spd_type)  # an agent's own labels: its +-50 m square
    assert ds.stats.zero_size_boxes >= 1 and ds.stats.unmapped_types >= 1
    car = list(f.gt.spd_type).index("vehicle.car")
    speed = np.linalg.norm(f.gt.boxes.velocity[car])
    assert speed == pytest.approx(6.0, abs=1e-6)  # 6 m/s along world x, in the vehicle LiDAR frame
    assert f.gt.boxes.frame == "vehicle_lidar" and f.gt.track_id[car] == f.gt.veh_track_id[car]
    assert f.gt.veh_track_id[list(f.gt.from_side).index("inf")] == "-1"
    vehicle_only = V2XSimDataset(FIXTURE, validity=GTValidity(roadside=None))[0].gt
    assert "inf" not in set(vehicle_only.from_side) and len(vehicle_only) == 3


def test_field_of_view_is_the_converters_wedge():
    fov = FieldOfView()
    xy = np.array([[10.0, 9.9], [10.0, 10.1], [50.0, 0.0], [50.1, 0.0], [-1.0, 0.0], [30.0, -29.0]])
    assert fov.contains(xy).tolist() == [True, False, True, False, False, True]
    assert FieldOfView(half_angle_deg=180.0).contains(xy).all()


def test_missing_roadside_sweep_falls_back_to_vehicle_only(ds):
    present = [f.infrastructure is not None for f in ds]
    assert present == [True, True, True, False, True, False, True]
    assert ds.stats.missing_infrastructure_frames == 1  # scene_5: no LIDAR_TOP_id_0 record
    assert ds.stats.missing_infrastructure_files == 1  # scene_1: the record's .bin is missing
    f = ds[5]
    assert f.T_veh_from_inf is None and f.latency_s == 0.0 and len(f.gt) == 4  # full GT all the same
    assert ds.entries[5].status is PairingStatus.MISSING_FRAME


@pytest.mark.parametrize("convention, expected", [
    (LatencyConvention.LETVIC, ["before_start", "ok", "ok", "ok", "before_start", "ok", "missing_frame"]),
    (LatencyConvention.DAIR, ["before_start", "ok", "ok", "ok", "before_start", "missing_frame", "missing_frame"]),
])
def test_latency_conventions(convention, expected):
    d = V2XSimDataset(FIXTURE, latency_frames=1, latency_convention=convention)
    assert [e.status.value for e in d.entries] == expected
    assert d[1].latency_s == pytest.approx(0.2) and d[1].infrastructure.frame_id == d.entries[0].synchronous_infrastructure_frame
    ms = V2XSimDataset(FIXTURE, latency_ms=400.0, latency_convention=convention)
    assert {e.latency_frames for e in ms.entries} == {2}


def test_load_points_false_and_clip(ds):
    light = ds.get(0, load_points=False)
    assert light.vehicle.points.shape == (0, 4) and len(light.gt) == len(ds[0].gt)
    clip = ds.clip("scene_5", start=1, length=2)
    assert [f.frame_id for f in clip.frames] == ds.frame_ids[5:7]


def test_configurable_agents_and_bad_arguments(copy):
    swapped = V2XSimDataset(FIXTURE, vehicle_agent=0, roadside_agent=1)
    assert len(swapped) == 6  # the roadside unit as the ego: 6 samples have its sweep record
    with pytest.raises(ConfigError, match="must differ"):
        V2XSimDataset(FIXTURE, vehicle_agent=1, roadside_agent=1)
    with pytest.raises(ConfigError, match="unknown split"):
        V2XSimDataset(FIXTURE, split="trainval")
    none = V2XSimDataset(FIXTURE, vehicle_agent=3)
    assert len(none) == 0 and none.stats.scenes_without_vehicle == 2


def test_devkit_reads_the_fixture_and_agrees_on_boxes(ds):
    """nuscenes-devkit's own loader opens the fixture; its sensor-frame boxes equal the reader's labels."""
    from nuscenes.nuscenes import NuScenes

    nusc = NuScenes(version=TABLES, dataroot=str(FIXTURE), verbose=False)
    sample = nusc.get("sample", ds.frame_ids[0])
    _, boxes, _ = nusc.get_sample_data(sample["data"]["LIDAR_TOP_id_1"])
    theirs = {b.token: b.center for b in boxes}
    labels = ds[0].vehicle.labels
    assert len(labels) > 0
    for tok, centre in zip(labels.token, labels.boxes.center):
        np.testing.assert_allclose(centre, theirs[tok], atol=1e-6)


# ---------------------------------------------------------------------------- errors
def test_wrong_or_partial_roots_are_named_errors(tmp_path):
    with pytest.raises(DataFormatError, match="neither a V2X-Seq-SPD root"):
        detect_format(tmp_path)
    (tmp_path / "sweeps").mkdir()
    with pytest.raises(DataFormatError, match="no V2X-Sim table folder"):
        detect_format(tmp_path)
    (tmp_path / TABLES).mkdir()
    (tmp_path / TABLES / "scene.json").write_text("[]")
    with pytest.raises(DataFormatError, match="missing V2X-Sim table.*sample.json"):
        open_dataset(tmp_path)
    spd = tmp_path / "spd"
    (spd / "vehicle-side").mkdir(parents=True)
    with pytest.raises(DataFormatError, match="partial V2X-Seq-SPD root.*cooperative/data_info.json"):
        open_dataset(spd)


def test_missing_table_is_named(copy):
    (copy / TABLES / "ego_pose.json").unlink()
    with pytest.raises(DataFormatError, match="ego_pose.json"):
        V2XSimDataset(copy)


def test_malformed_table_names_line_and_column(copy):
    (copy / TABLES / "sample.json").write_text('[{"token": "a",\n "timestamp": }]')
    with pytest.raises(DataFormatError, match=r"sample.json: malformed JSON at line 2"):
        V2XSimDataset(copy)


@pytest.mark.parametrize("table, edit, field", [
    ("sample_data", lambda rows: rows[0].pop("calibrated_sensor_token"), "[0].calibrated_sensor_token"),
    ("sample_data", lambda rows: rows[1].update(ego_pose_token="nowhere"), "[1].ego_pose_token"),
    ("sample_annotation", lambda rows: rows[2].update(instance_token="nowhere"), "[2].instance_token"),
    ("sample_annotation", lambda rows: rows[0].update(rotation=[0.0, 0.0, 0.0, 2.0]), "[0].rotation"),
    ("ego_pose", lambda rows: rows[0].update(translation=[1.0, "x", 0.0]), "[0].translation[1]"),
    ("instance", lambda rows: rows[0].update(category_token="nowhere"), "[0].category_token"),
    ("scene", lambda rows: rows[0].update(name="town05_a"), "[0].name"),
])
def test_bad_records_name_table_and_field(copy, table, edit, field):
    path = copy / TABLES / f"{table}.json"
    rows = json.loads(path.read_text())
    edit(rows)
    path.write_text(json.dumps(rows))
    with pytest.raises(DataFormatError) as err:
        V2XSimDataset(copy, split="train")[0]
    assert err.value.field == field and err.value.path.endswith(f"{table}.json")


@pytest.mark.parametrize("size, kind", [([2.0, 45.0, 1.5], "longer"), ([1.9, 4.5, 12.0], "taller")])
def test_implausible_boxes_dropped_and_counted(copy, size, kind):
    before = V2XSimDataset(copy)[0].gt
    car = str(before.token[list(before.spd_type).index("vehicle.car")])
    path = copy / TABLES / "sample_annotation.json"
    rows = json.loads(path.read_text())
    next(r for r in rows if r["token"] == car)["size"] = size  # nuScenes order: w, l, h
    path.write_text(json.dumps(rows))
    d = V2XSimDataset(copy)
    gt = d[0].gt
    assert len(gt) == len(before) - 1 and car not in set(gt.token) and "vehicle.car" not in set(gt.spd_type)
    assert car not in set(d.vehicle_frame(d.frame_ids[0]).labels.token)
    assert d.stats.implausible_boxes == 1 and d.stats.zero_size_boxes >= 1


def test_truncated_or_missing_vehicle_sweep_is_an_error(copy):
    d = V2XSimDataset(copy)
    sweep = d._vehicle[d.frame_ids[0]].path
    sweep.write_bytes(sweep.read_bytes()[:-3])
    with pytest.raises(DataFormatError, match="5 float32 values per point"):
        d[0]
    sweep.unlink()
    with pytest.raises(DataFormatError, match="does not exist"):
        d.get(0, load_points=False)


def test_inspect_reports_the_format(capsys):
    from letvic.cli import main

    assert main(["inspect", str(FIXTURE), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["format"] == "V2X-Sim 2.0" and out["pairs"] == 7 and out["missing_infrastructure"] == 2
    assert out["classes"] == {"bicycle": 7, "car": 7, "pedestrian": 7, "traffic_cone": 7}
    assert out["calibration"]["matched_objects"] == 10 and out["calibration"]["median_distance_with_offset"] < 1e-6
    assert main(["inspect", str(FIXTURE)]) == 0
    assert "format                  V2X-Sim 2.0" in capsys.readouterr().out


def _shift_roadside_sweep(root: Path, filename: str, counts: int) -> None:
    path = root / TABLES / "sample_data.json"
    rows = json.loads(path.read_text())
    row = next(r for r in rows if filename in r["filename"])
    row["timestamp"] += counts
    path.write_text(json.dumps(rows))


def test_reversed_roadside_timestamp_is_counted(copy):
    _shift_roadside_sweep(copy, "LIDAR_TOP_id_0/scene_1_000013.", 2)  # 0.4 s after the vehicle's sweep
    d = V2XSimDataset(copy)
    assert d.stats.negative_latency == 1
    assert V2XSimDataset(FIXTURE).stats.negative_latency == 0


def test_absurd_latency_is_an_error(copy):
    _shift_roadside_sweep(copy, "LIDAR_TOP_id_0/scene_1_000013.", 400)  # 80 s later
    with pytest.raises(DataFormatError, match=r"sample_data\.json, field 'timestamp': scene scene_1, sample .* -80 s apart"):
        V2XSimDataset(copy)
