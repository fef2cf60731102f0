"""nuScenes quaternions [w, x, y, z] <-> rotations: round trips, known values, bad input."""

import numpy as np
import pytest

from letvic.data.quaternion import (quaternion_from_rotation, rotation_from_quaternion, transform_from_pose,
                                    yaw_from_quaternion)
from letvic.geometry.transforms import rotation_z


def test_known_rotation_and_yaw():
    q = [np.cos(0.35), 0.0, 0.0, np.sin(0.35)]  # 0.7 rad about +z
    np.testing.assert_allclose(rotation_from_quaternion(q), rotation_z(0.7), atol=1e-12)
    assert yaw_from_quaternion(q) == pytest.approx(0.7)
    T = transform_from_pose(q, [1.0, 2.0, 3.0])
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3]) and np.testing.assert_allclose(T[3], [0, 0, 0, 1])


def test_round_trip_of_random_rotations():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = rotation_from_quaternion(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        back = quaternion_from_rotation(R)
        assert back[0] >= 0
        np.testing.assert_allclose(back, q if q[0] >= 0 else -q, atol=1e-9)


def test_bad_quaternions():
    with pytest.raises(ValueError, match="unit quaternion"):
        rotation_from_quaternion([0.0, 0.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="4 finite"):
        rotation_from_quaternion([1.0, 0.0, 0.0])
