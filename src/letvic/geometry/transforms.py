"""Rigid transforms as 4x4 float64 numpy matrices named ``T_<dst>_from_<src>``.

All functions accept and return ``np.ndarray``; a transform is always shape (4, 4), float64, with
last row (0, 0, 0, 1). Points are (N, 3) or (N, >=3) arrays in metres: only the first three columns
are transformed, extra columns (e.g. intensity) are carried through unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def make_transform(rotation: np.ndarray | Sequence, translation: np.ndarray | Sequence) -> np.ndarray:
    """Build a 4x4 transform from a 3x3 rotation and a translation.

    Args:
        rotation: (3, 3) rotation matrix.
        translation: 3 values, flat ``[x, y, z]`` or nested ``[[x], [y], [z]]`` (metres).

    Returns:
        (4, 4) float64 homogeneous transform.

    Raises:
        ValueError: if the shapes are not (3, 3) and 3 values, or any value is not finite.
    """
    R = np.asarray(rotation, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64).reshape(-1)
    if R.shape != (3, 3):
        raise ValueError(f"rotation must be 3x3, got shape {R.shape}")
    if t.shape != (3,):
        raise ValueError(f"translation must have 3 values, got {t.size}")
    if not (np.isfinite(R).all() and np.isfinite(t).all()):
        raise ValueError("rotation and translation must be finite")
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def rotation_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation about +z by ``yaw`` radians (counter-clockwise)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def compose(*transforms: np.ndarray) -> np.ndarray:
    """Matrix product of transforms, left to right: ``compose(T_a_from_b, T_b_from_c) = T_a_from_c``."""
    if not transforms:
        return np.eye(4)
    out = np.asarray(transforms[0], dtype=np.float64)
    for T in transforms[1:]:
        out = out @ np.asarray(T, dtype=np.float64)
    return out


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a transform: ``invert(T_a_from_b) = T_b_from_a``.

    Rigid transforms take the exact closed form (R^T, -R^T t). Affine ones (the scaled or mirrored
    vehicle frames of data augmentation) fall back to a general matrix inverse.
    """
    T = np.asarray(T, dtype=np.float64)
    R, t = T[:3, :3], T[:3, 3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9):
        return np.linalg.inv(T)
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (Frobenius norm) to a slightly non-orthonormal 3x3 ``R``.

    Uses the SVD ``R = U S V^T -> U V^T`` with the sign fixed so that det = +1. Real SPD infrastructure
    calibrations have rotations whose rows deviate from unit length by ~1e-3.

    Raises:
        ValueError: if ``R`` is not 3x3, not finite, or degenerate (rank < 3).
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise ValueError(f"expected a finite 3x3 matrix, got shape {R.shape}")
    U, S, Vt = np.linalg.svd(R)
    if S[-1] < 1e-6 * max(S[0], 1e-12):
        raise ValueError(f"rotation matrix is degenerate (singular values {S})")
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def is_rigid(T: np.ndarray, atol: float = 1e-6) -> bool:
    """True when ``T`` is a 4x4 transform with an orthonormal, right-handed rotation."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        return False
    R = T[:3, :3]
    return (
        np.allclose(R.T @ R, np.eye(3), atol=atol)
        and abs(np.linalg.det(R) - 1.0) < atol * 10
        and np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=atol)
    )


def transform_points(T_dst_from_src: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a transform to points.

    Args:
        T_dst_from_src: (4, 4).
        points: (N, D) with D >= 3; columns 0..2 are x, y, z in ``src`` (metres), the rest are copied.

    Returns:
        (N, D) array of the same dtype with x, y, z in ``dst``.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f"points must be (N, >=3), got shape {points.shape}")
    T = np.asarray(T_dst_from_src, dtype=np.float64)
    out = points.copy()
    xyz = points[:, :3].astype(np.float64)
    out[:, :3] = (xyz @ T[:3, :3].T + T[:3, 3]).astype(points.dtype)
    return out


def transform_vectors(T_dst_from_src: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """Rotate free vectors (velocities, directions) of shape (N, 3); the translation does not apply."""
    vectors = np.asarray(vectors, dtype=np.float64)
    return vectors @ np.asarray(T_dst_from_src, dtype=np.float64)[:3, :3].T


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles (radians) into [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi if np.ndim(angle) else float(
        (angle + np.pi) % (2.0 * np.pi) - np.pi
    )


def yaw_of(T: np.ndarray) -> float:
    """Heading (radians) of the transform's x axis projected on the ground plane of the destination."""
    T = np.asarray(T, dtype=np.float64)
    return float(np.arctan2(T[1, 0], T[0, 0]))
