import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from letvic.geometry import Boxes3D, compose, invert, make_transform, rotation_z

f = st.floats(-50.0, 50.0, allow_nan=False)


@given(f, f, f, f, f, st.floats(-4, 4), f, f)
@settings(max_examples=60, deadline=None)
def test_transform_round_trip(yaw_t, tx, ty, cx, cy, yaw_b, vx, vy):
    boxes = Boxes3D([[cx, cy, 1.0]], [[4.0, 2.0, 1.5]], [yaw_b], [[vx, vy]], frame="a")
    T_b_from_a = make_transform(rotation_z(yaw_t), [tx, ty, 0.5])
    back = boxes.transform(T_b_from_a, "b").transform(invert(T_b_from_a), "a")
    assert back.frame == "a"
    np.testing.assert_allclose(back.center, boxes.center, atol=1e-8)
    np.testing.assert_allclose(np.cos(back.yaw - boxes.yaw), 1.0, atol=1e-9)
    np.testing.assert_allclose(back.velocity, boxes.velocity, atol=1e-8)
    np.testing.assert_allclose(back.size, boxes.size)


def test_transform_hand_computed():
    # box at (1, 0), heading +x, moving +x at 2 m/s; the new frame is rotated +90 deg and shifted by (5, 0)
    boxes = Boxes3D([[1.0, 0.0, 0.0]], [[4.0, 2.0, 1.5]], [0.0], [[2.0, 0.0]])
    T = make_transform(rotation_z(np.pi / 2), [5.0, 0.0, 0.0])
    out = boxes.transform(T, "other")
    np.testing.assert_allclose(out.center, [[5.0, 1.0, 0.0]], atol=1e-12)
    assert out.yaw[0] == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(out.velocity, [[0.0, 2.0]], atol=1e-12)


def test_compose_matches_two_steps():
    boxes = Boxes3D([[3.0, -2.0, 0.4]], [[4.0, 2.0, 1.5]], [0.3], [[1.0, 0.5]], frame="a")
    T1 = make_transform(rotation_z(0.7), [1.0, 2.0, 0.0])
    T2 = make_transform(rotation_z(-1.9), [-4.0, 0.5, 1.0])
    two = boxes.transform(T1, "b").transform(T2, "c")
    one = boxes.transform(compose(T2, T1), "c")
    np.testing.assert_allclose(two.center, one.center, atol=1e-9)
    np.testing.assert_allclose(two.yaw, one.yaw, atol=1e-9)


def test_shapes_validated_and_empty():
    with pytest.raises(ValueError):
        Boxes3D(np.zeros((2, 3)), np.zeros((3, 3)), np.zeros(2))
    e = Boxes3D.empty("world")
    assert len(e) == 0 and e.transform(np.eye(4), "x").frame == "x"
    assert len(Boxes3D.concatenate([], frame="world")) == 0
    with pytest.raises(ValueError):
        Boxes3D.concatenate([Boxes3D.empty("a"), Boxes3D.empty("b")])


def test_contains_points_and_corners():
    boxes = Boxes3D([[0.0, 0.0, 0.0]], [[4.0, 2.0, 2.0]], [np.pi / 2])
    pts = np.array([[0.0, 1.9, 0.0], [1.9, 0.0, 0.0], [0.0, 0.0, 1.1]])
    np.testing.assert_array_equal(boxes.contains_points(pts)[0], [True, False, False])
    corners = boxes.corners_bev()[0]
    np.testing.assert_allclose(np.abs(corners).max(axis=0), [1.0, 2.0], atol=1e-12)
