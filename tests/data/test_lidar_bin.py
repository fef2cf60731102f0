"""nuScenes-style .pcd.bin sweeps: 5 float32 per point, the first four read; NaN rows; bad files."""

import numpy as np
import pytest

from letvic.data.lidar_bin import read_lidar_bin, read_lidar_bin_with_count, write_lidar_bin
from letvic.errors import DataFormatError


def test_round_trip_keeps_four_columns(tmp_path):
    pts = np.array([[1.0, 2.0, 3.0, 0.5], [-4.0, 5.5, -0.25, 1.0]])
    path = tmp_path / "a.pcd.bin"
    write_lidar_bin(path, pts, ring=[3, 7])
    assert path.stat().st_size == 2 * 5 * 4
    np.testing.assert_array_equal(read_lidar_bin(path), pts.astype(np.float32))
    assert np.fromfile(path, dtype="<f4").reshape(-1, 5)[:, 4].tolist() == [3.0, 7.0]


def test_nan_rows_are_dropped_and_counted(tmp_path):
    raw = np.array([[1, 2, 3, 4, 0], [np.nan, 0, 0, 1, 0], [5, 6, 7, 8, 0]], dtype="<f4")
    path = tmp_path / "b.bin"
    raw.tofile(path)
    points, dropped, clipped = read_lidar_bin_with_count(path)
    assert dropped == 1 and clipped == 0 and points.shape == (2, 4)


def test_intensity_outside_0_255_is_clipped_and_counted(tmp_path):
    raw = np.array([[1, 2, 3, 300, 0], [4, 5, 6, -2, 0], [7, 8, 9, 0.5, 0]], dtype="<f4")
    path = tmp_path / "i.bin"
    raw.tofile(path)
    points, dropped, clipped = read_lidar_bin_with_count(path)
    assert dropped == 0 and clipped == 2
    np.testing.assert_array_equal(points[:, 3], [255.0, 0.0, 0.5])


def test_truncated_and_missing_files(tmp_path):
    path = tmp_path / "c.bin"
    np.zeros(7, dtype="<f4").tofile(path)
    with pytest.raises(DataFormatError, match="5 float32 values per point"):
        read_lidar_bin(path)
    with pytest.raises(DataFormatError, match="does not exist"):
        read_lidar_bin(tmp_path / "none.bin")
