import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from letvic.geometry import (
    compose,
    invert,
    is_rigid,
    make_transform,
    orthonormalize,
    rotation_z,
    transform_points,
    wrap_angle,
    yaw_of,
)

angles = st.floats(-10.0, 10.0, allow_nan=False)
coords = st.floats(-1e3, 1e3, allow_nan=False)


def _random_rotation(a: float, b: float, c: float) -> np.ndarray:
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    return rotation_z(c) @ Ry @ Rx


@given(angles, angles, angles, coords, coords, coords)
@settings(max_examples=60, deadline=None)
def test_invert_round_trip(a, b, c, x, y, z):
    T = make_transform(_random_rotation(a, b, c), [x, y, z])
    assert is_rigid(T)
    np.testing.assert_allclose(compose(T, invert(T)), np.eye(4), atol=1e-9)
    np.testing.assert_allclose(invert(invert(T)), T, atol=1e-9)


@given(angles, coords, coords, angles, coords)
@settings(max_examples=60, deadline=None)
def test_compose_reads_right_to_left(y1, x1, z1, y2, x2):
    T_a_from_b = make_transform(rotation_z(y1), [x1, 0.0, z1])
    T_b_from_c = make_transform(rotation_z(y2), [x2, 1.0, 0.0])
    p_c = np.array([[1.0, 2.0, 3.0, 7.0]])
    p_a = transform_points(T_a_from_b, transform_points(T_b_from_c, p_c))
    np.testing.assert_allclose(transform_points(compose(T_a_from_b, T_b_from_c), p_c), p_a, atol=1e-8)
    assert p_a[0, 3] == 7.0  # extra columns carried through


def test_hand_computed_transform():
    # 90 degrees about z, then +10 in x: (1, 0, 0) -> (0, 1, 0) -> (10, 1, 0)
    T = make_transform(rotation_z(np.pi / 2), [[10.0], [0.0], [0.0]])
    np.testing.assert_allclose(transform_points(T, np.array([[1.0, 0.0, 0.0]])), [[10.0, 1.0, 0.0]], atol=1e-12)
    assert yaw_of(T) == pytest.approx(np.pi / 2)


def test_translation_nested_or_flat():
    R = np.eye(3)
    np.testing.assert_array_equal(make_transform(R, [1, 2, 3]), make_transform(R, [[1], [2], [3]]))
    with pytest.raises(ValueError):
        make_transform(R, [1, 2])
    with pytest.raises(ValueError):
        make_transform(np.eye(2), [1, 2, 3])
    with pytest.raises(ValueError):
        make_transform(R, [1, np.nan, 3])


@given(angles, angles, angles, st.integers(0, 2**31 - 1))
@settings(max_examples=60, deadline=None)
def test_orthonormalize_recovers_rotation(a, b, c, seed):
    R = _random_rotation(a, b, c)
    noisy = R + np.random.default_rng(seed).normal(scale=1e-3, size=(3, 3))
    Rn = orthonormalize(noisy)
    np.testing.assert_allclose(Rn.T @ Rn, np.eye(3), atol=1e-10)
    assert np.linalg.det(Rn) == pytest.approx(1.0)
    assert np.abs(Rn - R).max() < 1e-2


def test_orthonormalize_rejects_degenerate():
    with pytest.raises(ValueError):
        orthonormalize(np.zeros((3, 3)))


@given(st.floats(-100.0, 100.0, allow_nan=False))
def test_wrap_angle_range(a):
    w = wrap_angle(a)
    assert -np.pi <= w < np.pi
    assert np.cos(w) == pytest.approx(np.cos(a), abs=1e-9)
    assert np.sin(w) == pytest.approx(np.sin(a), abs=1e-9)
    arr = wrap_angle(np.array([a, a + 2 * np.pi]))
    np.testing.assert_allclose(np.cos(arr), np.cos(a), atol=1e-9)


def test_invert_affine_falls_back_to_general_inverse():
    A = make_transform(np.diag([1.1, -1.1, 1.1]) @ rotation_z(0.4), [1.0, -2.0, 0.3])
    np.testing.assert_allclose(invert(A) @ A, np.eye(4), atol=1e-12)
