"""Calibration JSON layouts of SPD against hand-computed transforms."""

from __future__ import annotations

import json

import numpy as np
import pytest

from letvic.data.spd_calib import CalibKind, read_calibration, read_json, write_calibration
from letvic.errors import DataFormatError
from letvic.geometry.transforms import is_rigid

R90 = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # 90 degrees about z


def _write(path, obj):
    path.write_text(json.dumps(obj))
    return path


@pytest.mark.parametrize("translation", [[[1.0], [2.0], [3.0]], [1.0, 2.0, 3.0]])
def test_lidar_to_novatel_nested_or_flat(tmp_path, translation):
    p = _write(tmp_path / "l2n.json", {"transform": {"rotation": R90, "translation": translation}})
    T = read_calibration(p, CalibKind.LIDAR_TO_NOVATEL)
    # the LiDAR point (1, 0, 0) is at R90 @ (1,0,0) + t = (0, 1, 0) + (1, 2, 3) in the NovAtel frame
    np.testing.assert_allclose(T @ [1.0, 0.0, 0.0, 1.0], [1.0, 3.0, 3.0, 1.0])


@pytest.mark.parametrize("kind", [CalibKind.NOVATEL_TO_WORLD, CalibKind.VIRTUALLIDAR_TO_WORLD])
@pytest.mark.parametrize("translation", [[[10.0], [-5.0], [0.5]], [10.0, -5.0, 0.5]])
def test_top_level_layouts(tmp_path, kind, translation):
    p = _write(tmp_path / "c.json", {"rotation": R90, "translation": translation, "relative_error": {}})
    T = read_calibration(p, kind)
    np.testing.assert_allclose(T @ [0.0, 2.0, 0.0, 1.0], [8.0, -5.0, 0.5, 1.0])


def test_wrapped_layout_required_for_lidar_to_novatel(tmp_path):
    p = _write(tmp_path / "c.json", {"rotation": R90, "translation": [0, 0, 0]})
    with pytest.raises(DataFormatError, match="transform"):
        read_calibration(p, CalibKind.LIDAR_TO_NOVATEL)


def test_slightly_off_rotation_is_reorthonormalised(tmp_path):
    R = np.array(R90) * 1.002
    R[0, 2] = 1e-3
    p = _write(tmp_path / "v.json", {"rotation": R.tolist(), "translation": [[0], [0], [0]]})
    T = read_calibration(p, CalibKind.VIRTUALLIDAR_TO_WORLD)
    assert is_rigid(T, atol=1e-9)
    np.testing.assert_allclose(T[:3, :3], R90, atol=2e-3)


@pytest.mark.parametrize(
    "obj, field",
    [
        ({"translation": [0, 0, 0]}, "rotation"),
        ({"rotation": R90}, "translation"),
        ({"rotation": [[1, 0], [0, 1]], "translation": [0, 0, 0]}, "rotation"),
        ({"rotation": R90, "translation": [0, 0]}, "translation"),
        ({"rotation": R90, "translation": ["a", 0, 0]}, "translation"),
        ({"rotation": [[2, 0, 0], [0, 1, 0], [0, 0, 1]], "translation": [0, 0, 0]}, "rotation"),
        ({"rotation": [[-1, 0, 0], [0, 1, 0], [0, 0, 1]], "translation": [0, 0, 0]}, "rotation"),
    ],
)
def test_bad_fields_are_named(tmp_path, obj, field):
    p = _write(tmp_path / "bad.json", obj)
    with pytest.raises(DataFormatError) as err:
        read_calibration(p, CalibKind.NOVATEL_TO_WORLD)
    assert err.value.field == field and "bad.json" in str(err.value)


def test_malformed_and_missing_json(tmp_path):
    p = tmp_path / "m.json"
    p.write_text('{"rotation": [[1, 0, 0],')
    with pytest.raises(DataFormatError, match="malformed JSON at line 1"):
        read_json(p)
    with pytest.raises(DataFormatError, match="does not exist"):
        read_calibration(tmp_path / "nope.json", CalibKind.NOVATEL_TO_WORLD)


@pytest.mark.parametrize("kind", list(CalibKind))
def test_write_read_round_trip(tmp_path, kind):
    c, s = np.cos(0.7), np.sin(0.7)
    T = np.array([[c, -s, 0, 1.5], [s, c, 0, -2.0], [0, 0, 1, 0.25], [0, 0, 0, 1]])
    write_calibration(tmp_path / "rt.json", T, kind)
    raw = json.loads((tmp_path / "rt.json").read_text())
    body = raw["transform"] if kind is CalibKind.LIDAR_TO_NOVATEL else raw
    assert body["translation"] == [[1.5], [-2.0], [0.25]]  # SPD's nested layout
    _assert_written_as(read_calibration(tmp_path / "rt.json", kind), T)


def _assert_written_as(back, T):
    """``back`` is ``T`` at the written precision: rotation entries to 1e-10, translations to 1e-6 m."""
    np.testing.assert_allclose(back[:3, :3], T[:3, :3], rtol=0, atol=0.5e-10 + 1e-15)
    np.testing.assert_allclose(back[:3, 3], T[:3, 3], rtol=0, atol=0.5e-6 + 4 * np.spacing(np.abs(T[:3, 3]).max()))
    assert is_rigid(back, atol=1e-9)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from letvic.geometry.transforms import make_transform, rotation_z  # noqa: E402

_finite = st.floats(-1e4, 1e4, allow_nan=False)


@settings(max_examples=30, deadline=None)
@given(yaw=st.floats(-np.pi, np.pi), tilt=st.floats(-0.1, 0.1), t=st.tuples(_finite, _finite, _finite),
       kind=st.sampled_from(list(CalibKind)), flat=st.booleans())
def test_round_trip_property(tmp_path_factory, yaw, tilt, t, kind, flat):
    c, s = np.cos(tilt), np.sin(tilt)
    R = rotation_z(yaw) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    T = make_transform(R, t)
    path = tmp_path_factory.mktemp("calib") / "c.json"
    write_calibration(path, T, kind)
    if flat:  # the same file with a flat translation
        raw = json.loads(path.read_text())
        body = raw["transform"] if kind.wrapped else raw
        body["translation"] = [v[0] for v in body["translation"]]
        path.write_text(json.dumps(raw))
    _assert_written_as(read_calibration(path, kind), T)


def test_a_rotation_whose_product_overflows_is_refused_without_a_warning(recwarn):
    import pytest

    from letvic.data.spd_calib import transform_from_json
    from letvic.errors import DataFormatError

    with pytest.raises(DataFormatError, match="not a rotation matrix"):
        transform_from_json({"rotation": [[1e200, 0, 0], [0, 1, 0], [0, 0, 1]], "translation": [0, 0, 0]}, "c.json")
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
