"""The fixed precision rule of letvic.data.precision, and the writers that follow it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from letvic.data.pcd import read_pcd, write_pcd
from letvic.data.precision import (
    ANGLE_DECIMALS,
    LENGTH_DECIMALS,
    UNIT_DECIMALS,
    VALUE_DECIMALS,
    fixed,
    fixed_array,
    fixed_list,
    fixed_points,
    fixed_tree,
)
from letvic.data.spd_calib import CalibKind, read_calibration, write_calibration
from letvic.data.structures import DatasetSplit
from letvic.data.spd_writer import SPDWriter
from letvic.geometry.transforms import is_rigid, make_transform, rotation_z


def _noisy(v: float, ulps: int) -> float:
    """``v`` moved by ``ulps`` units in the last place (the size of float noise between CPUs)."""
    for _ in range(abs(ulps)):
        v = float(np.nextafter(v, np.inf if ulps > 0 else -np.inf))
    return v


# the issue's example: the same yaw on two CPUs, differing in the 16th significant digit
ISSUE_PAIR = (-1.1195229730548681, -1.1195229730548686)


def test_values_that_differ_in_the_16th_digit_are_written_identically():
    a, b = ISSUE_PAIR
    assert a != b
    assert fixed(a, ANGLE_DECIMALS) == fixed(b, ANGLE_DECIMALS) == -1.119522973
    assert json.dumps(fixed(a, ANGLE_DECIMALS)) == json.dumps(fixed(b, ANGLE_DECIMALS)) == "-1.119522973"
    rng = np.random.default_rng(0)
    for decimals, scale in ((LENGTH_DECIMALS, 200.0), (ANGLE_DECIMALS, np.pi), (UNIT_DECIMALS, 1.0),
                            (VALUE_DECIMALS, 1.0)):
        values = rng.uniform(-scale, scale, 500)
        for v in values:
            for ulps in (-3, -1, 1, 3):
                assert json.dumps(fixed(v, decimals)) == json.dumps(fixed(_noisy(v, ulps), decimals)), (v, decimals)


def test_the_rule_writes_short_numbers_and_is_idempotent():
    rng = np.random.default_rng(1)
    for decimals in (LENGTH_DECIMALS, ANGLE_DECIMALS, UNIT_DECIMALS):
        values = fixed_array(rng.uniform(-500, 500, 2000), decimals)
        assert np.array_equal(fixed_array(values, decimals), values)
        # the shortest repr of each value has at most `decimals` decimals: no float tail in the file
        assert all(len(repr(float(v)).split(".")[1]) <= decimals for v in values if "e" not in repr(float(v)))
    assert fixed(0.1234565001, 6) == 0.123457 and fixed(12.5e-7, 6) == 1e-06
    assert fixed_list(np.array([1.0, 2.00000000004]), 6) == [1.0, 2.0]


def test_negative_zero_and_non_finite_values():
    assert json.dumps(fixed(-1e-17, LENGTH_DECIMALS)) == "0.0"
    assert json.dumps(fixed(-0.0, ANGLE_DECIMALS)) == "0.0"
    assert np.isnan(fixed(float("nan"), 6)) and fixed(float("inf"), 6) == float("inf")


def test_fixed_tree_rounds_floats_only():
    tree = {"mAP": 0.12345678912345, "IDS": 3, "ok": True, "name": "car", "none": None,
            "per_class": {"car": [np.float32(0.5), np.float64(1 / 3), (2.0000000000001, 7)]}}
    out = fixed_tree(tree)
    assert out == {"mAP": 0.123456789, "IDS": 3, "ok": True, "name": "car", "none": None,
                   "per_class": {"car": [0.5, 0.333333333, [2.0, 7]]}}
    assert type(out["IDS"]) is int and type(out["ok"]) is bool
    assert json.dumps(fixed_tree({"a": ISSUE_PAIR[0]})) == json.dumps(fixed_tree({"a": ISSUE_PAIR[1]}))


def test_points_on_the_grid():
    rng = np.random.default_rng(2)
    xyz = rng.uniform(-150, 150, (5000, 4))
    p = fixed_points(xyz)
    assert p.dtype == np.float32
    np.testing.assert_array_equal(fixed_points(p), p)  # idempotent, bit for bit
    np.testing.assert_allclose(p, xyz, rtol=0, atol=5e-6 + 8e-6)  # half a grid step + half a float32 step at 150 m
    noisy = xyz * (1 + 1e-15)
    assert np.count_nonzero(fixed_points(noisy) != p) <= 1  # float noise: one value in ~1e9 crosses a boundary


def test_pcd_files_hold_the_grid_points(tmp_path):
    rng = np.random.default_rng(3)
    pts = rng.uniform(-60, 60, (300, 4))
    pts[:, 3] = np.abs(pts[:, 3])  # intensities in 0-255 (the reader clips others)
    write_pcd(tmp_path / "a.pcd", pts)
    write_pcd(tmp_path / "b.pcd", pts * (1 + 2e-16))  # float noise
    np.testing.assert_array_equal(read_pcd(tmp_path / "a.pcd"), fixed_points(pts))
    assert (tmp_path / "a.pcd").read_bytes() == (tmp_path / "b.pcd").read_bytes()


def test_calibration_files_at_the_fixed_precision(tmp_path):
    yaw = 0.7853981633974483
    T = make_transform(rotation_z(yaw), [1234.5678901234567, -0.1 - 0.2, 3.0])
    write_calibration(tmp_path / "a.json", T, CalibKind.NOVATEL_TO_WORLD)
    T_noisy = T.copy()
    T_noisy[:3, :] = np.nextafter(T_noisy[:3, :], np.inf)
    write_calibration(tmp_path / "b.json", T_noisy, CalibKind.NOVATEL_TO_WORLD)
    assert (tmp_path / "a.json").read_text() == (tmp_path / "b.json").read_text()
    obj = json.loads((tmp_path / "a.json").read_text())
    assert obj["translation"] == [[1234.56789], [-0.3], [3.0]]
    assert obj["rotation"][0] == [0.7071067812, -0.7071067812, 0.0]
    back = read_calibration(tmp_path / "a.json", CalibKind.NOVATEL_TO_WORLD)
    assert is_rigid(back, atol=1e-9)  # read back without re-orthonormalisation
    np.testing.assert_allclose(back, T, rtol=0, atol=5e-7)


def test_spd_labels_and_offsets_at_the_fixed_precision(tmp_path, scene):
    def write(root, record):
        with SPDWriter(root) as w:
            w.add_sequence(record)
            w.finish(DatasetSplit(val=["0001"]))

    rec = scene.build(scene.Spec(offset=(0.1 + 0.2, -1 / 3)))
    write(tmp_path / "a", rec)
    for f in rec.vehicle_frames + rec.infrastructure_frames:  # the same scene, with float noise
        f.labels.boxes.center[:] = np.nextafter(f.labels.boxes.center, np.inf)
        f.labels.boxes.yaw[:] = np.nextafter(f.labels.boxes.yaw, -np.inf)
    write(tmp_path / "b", rec)
    for rel in ("vehicle-side/label/lidar/000001.json", "infrastructure-side/label/virtuallidar/001001.json"):
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    label = json.loads((tmp_path / "a/vehicle-side/label/lidar/000001.json").read_text())[0]
    for v in [*label["3d_location"].values(), *label["3d_dimensions"].values()]:
        assert fixed(v, LENGTH_DECIMALS) == v
    assert fixed(label["rotation"], ANGLE_DECIMALS) == label["rotation"]
    coop = json.loads((tmp_path / "a/cooperative/data_info.json").read_text())
    assert coop[0]["system_error_offset"] == {"delta_x": 0.3, "delta_y": -0.333333}


@pytest.mark.parametrize("decimals, scale", [(LENGTH_DECIMALS, 1000.0), (ANGLE_DECIMALS, np.pi), (UNIT_DECIMALS, 1.0)])
def test_rounding_moves_a_value_by_half_a_step_at_most(decimals, scale):
    values = np.random.default_rng(4).uniform(-scale, scale, 10000)
    moved = np.abs(fixed_array(values, decimals) - values)
    assert moved.max() <= 0.5 * 10.0 ** -decimals + 4 * np.spacing(scale)
