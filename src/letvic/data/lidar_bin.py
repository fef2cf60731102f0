"""nuScenes-style LiDAR sweep files (``*.pcd.bin``, V2X-Sim 2.0): flat float32 records <-> (N, 4) points.

A sweep is a headerless little-endian float32 array of ``N x 5`` values per point: x, y, z (metres,
the LiDAR frame), intensity, and a fifth value (nuScenes: the ring index; V2X-Sim 2.0 keeps the
same layout). letvic reads the first four, as the V2X-Sim tools (``reshape(-1, 5)[:, :4]``) and the
LET-VIC release (``load_dim=5, use_dim=4``) do. Rows with a non-finite x, y, z or intensity (or one
beyond ``letvic.data.pcd.MAX_ABS_POINT_VALUE`` in magnitude) are dropped and counted, and an
intensity outside ``letvic.data.pcd.INTENSITY_RANGE`` (0-255) is clipped into it and counted
(:func:`letvic.data.pcd.clean_points`, the PCD reader's rule); a missing
file, or one whose size is not a whole number of records, is a :class:`~letvic.errors.DataFormatError`
naming it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from letvic.data.pcd import clean_points
from letvic.data.precision import fixed_points
from letvic.errors import DataFormatError

#: float32 values per point in the file.
VALUES_PER_POINT = 5


def read_lidar_bin_with_count(path: str | Path) -> tuple[np.ndarray, int, int]:
    """(N, 4) float32 x, y, z, intensity of a sweep file, the number of non-finite rows dropped and the
    number of intensities clipped into ``INTENSITY_RANGE``."""
    path = Path(path)
    try:
        raw = np.fromfile(path, dtype="<f4")
    except FileNotFoundError:
        raise DataFormatError(path, "LiDAR sweep file does not exist") from None
    except OSError as exc:
        raise DataFormatError(path, f"cannot read LiDAR sweep file ({exc})") from None
    if raw.size % VALUES_PER_POINT:
        raise DataFormatError(path, f"expected {VALUES_PER_POINT} float32 values per point, got {raw.size} values "
                                    f"({path.stat().st_size} bytes): truncated or not a nuScenes-style .bin sweep")
    points, dropped, clipped = clean_points(raw.reshape(-1, VALUES_PER_POINT)[:, :4].astype(np.float32))
    return np.ascontiguousarray(points), dropped, clipped


def read_lidar_bin(path: str | Path) -> np.ndarray:
    """(N, 4) float32 points of a sweep file (see the module docstring)."""
    return read_lidar_bin_with_count(path)[0]


def write_lidar_bin(path: str | Path, points: np.ndarray, ring: np.ndarray | None = None) -> None:
    """Write (N, 4) x, y, z, intensity (and an optional (N,) ring index, default 0) as a ``.pcd.bin`` sweep.

    Points are put on the 1e-5 grid of :mod:`letvic.data.precision` before the float32 cast.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 4)
    ring_col = np.zeros(len(pts)) if ring is None else np.asarray(ring, dtype=np.float64).reshape(-1)
    if ring_col.shape[0] != pts.shape[0]:
        raise ValueError(f"ring has {ring_col.shape[0]} entries for {pts.shape[0]} points")
    out = np.concatenate([fixed_points(pts), np.rint(ring_col)[:, None].astype(np.float32)], axis=1)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out.astype("<f4").tofile(path)
