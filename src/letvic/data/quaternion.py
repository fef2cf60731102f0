"""Unit quaternions of nuScenes-style tables (``[w, x, y, z]``) <-> 3x3 rotation matrices and poses.

nuScenes (and V2X-Sim 2.0, which uses its tables) stores every rotation - ego poses, sensor mounts,
annotation boxes - as a unit quaternion ``[w, x, y, z]`` (scalar first, Hamilton convention, active
rotation of the child frame's axes into the parent frame), next to a translation ``[x, y, z]`` in
metres. A pose record is therefore ``T_<parent>_from_<child>`` (ego_pose: ``T_world_from_ego``,
calibrated_sensor: ``T_ego_from_lidar``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from letvic.geometry.transforms import make_transform

#: Largest deviation of a stored quaternion's norm from 1 that is silently normalised away.
MAX_NORM_DEVIATION: float = 1e-3


def rotation_from_quaternion(q_wxyz: Sequence[float] | np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of the quaternion ``[w, x, y, z]`` (normalised first).

    Raises:
        ValueError: not 4 finite numbers, or a norm further than ``MAX_NORM_DEVIATION`` from 1.
    """
    q = np.asarray(q_wxyz, dtype=np.float64).reshape(-1)
    if q.shape != (4,) or not np.isfinite(q).all():
        raise ValueError(f"expected a quaternion of 4 finite numbers [w, x, y, z], got {list(q)}")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > MAX_NORM_DEVIATION:
        raise ValueError(f"expected a unit quaternion [w, x, y, z], got norm {norm:.6f}")
    w, x, y, z = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_from_rotation(R: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion ``[w, x, y, z]`` with ``w >= 0`` of a (3, 3) rotation matrix."""
    R = np.asarray(R, dtype=np.float64)
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def transform_from_pose(rotation_wxyz: Sequence[float], translation: Sequence[float]) -> np.ndarray:
    """(4, 4) ``T_parent_from_child`` of a nuScenes pose record (quaternion ``[w, x, y, z]``, metres).

    Raises:
        ValueError: a bad quaternion (see :func:`rotation_from_quaternion`) or translation.
    """
    return make_transform(rotation_from_quaternion(rotation_wxyz), translation)


def yaw_from_quaternion(q_wxyz: Sequence[float]) -> float:
    """Heading (radians, about +z) of the rotated x axis of ``[w, x, y, z]``, projected on the ground plane."""
    R = rotation_from_quaternion(q_wxyz)
    return float(np.arctan2(R[1, 0], R[0, 0]))
