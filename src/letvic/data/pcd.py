"""PCD point-cloud files (v0.7, as in V2X-Seq-SPD): read to and write from (N, 4) float32 arrays.

Parsing is delegated to ``pypcd4``; this module adds the SPD conventions: the fields are x, y, z
(metres) and intensity (0-255); rows with a non-finite x, y or z are dropped; a missing intensity
field reads as 0; a missing, truncated or corrupt file raises :class:`letvic.errors.DataFormatError`
naming the file. Written points lie on the 1e-5 grid of :mod:`letvic.data.precision` (then float32).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from letvic.data.precision import fixed_points
from letvic.errors import DataFormatError

#: PCD ``DATA`` encodings accepted by :func:`write_pcd` (all three are read).
PCD_ENCODINGS: tuple[str, ...] = ("ascii", "binary", "binary_compressed")

_XYZI = ("x", "y", "z", "intensity")


def read_pcd_with_count(path: str | Path) -> tuple[np.ndarray, int]:
    """Read a PCD file and report how many rows were dropped as non-finite.

    Args:
        path: the ``.pcd`` file.

    Returns:
        ``(points, num_dropped)``: points (N, 4) float32 x, y, z (metres), intensity; ``num_dropped``
        the number of rows whose x, y or z was NaN / inf and that were removed.

    Raises:
        DataFormatError: the file is missing, has no x / y / z field, or its data section is
            truncated or cannot be decoded.
    """
    from pypcd4 import PointCloud

    path = Path(path)
    if not path.is_file():
        raise DataFormatError(path, "point-cloud file does not exist")
    try:
        cloud = PointCloud.from_path(path)
    except Exception as exc:  # pypcd4 raises ValueError / RuntimeError / KeyError / lzf errors
        raise DataFormatError(path, f"cannot parse PCD file ({type(exc).__name__}: {exc})") from None
    expected = int(cloud.metadata.points)
    data = cloud.pc_data
    if data is None or data.shape[0] != expected:
        got = 0 if data is None else data.shape[0]
        raise DataFormatError(path, f"PCD header promises {expected} points but the file holds {got} (truncated?)",
                              field="POINTS")
    names = data.dtype.names or ()
    for name in ("x", "y", "z"):
        if name not in names:
            raise DataFormatError(path, f"PCD has fields {list(names)}; expected x, y, z, intensity", field="FIELDS")
    out = np.empty((expected, 4), dtype=np.float32)
    for col, name in enumerate(_XYZI):
        if name in names:
            column = data[name]
            if column.ndim != 1:  # COUNT > 1: keep the first element
                column = column.reshape(expected, -1)[:, 0]
            out[:, col] = column
        else:
            out[:, col] = 0.0
    finite = np.isfinite(out[:, :3]).all(axis=1)
    dropped = int(expected - np.count_nonzero(finite))
    if dropped:
        out = out[finite]
    return out, dropped


def read_pcd(path: str | Path) -> np.ndarray:
    """Read a PCD file as (N, 4) float32 x, y, z (metres), intensity, with non-finite rows dropped.

    Raises:
        DataFormatError: missing, truncated or corrupt file (the message names it).
    """
    return read_pcd_with_count(path)[0]


def write_pcd(path: str | Path, points: np.ndarray, encoding: str = "binary") -> None:
    """Write (N, 4) points as a PCD v0.7 file with float32 fields x y z intensity.

    Args:
        path: destination file; parent folders are created.
        points: (N, 4) array of x, y, z (metres) and intensity (0-255); rounded to multiples of
            1e-5 (:func:`letvic.data.precision.fixed_points`), then cast to float32. Points already on
            that grid are written bit for bit; others move by at most 5e-6 m (plus the float32 cast).
        encoding: "ascii", "binary" or "binary_compressed".

    Raises:
        ValueError: on a bad shape or an unknown encoding.
    """
    from pypcd4 import Encoding, PointCloud

    if encoding not in PCD_ENCODINGS:
        raise ValueError(f"unknown PCD encoding {encoding!r}; expected one of {PCD_ENCODINGS}")
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] != 4:
        raise ValueError(f"points must be (N, 4) x, y, z, intensity; got shape {pts.shape}")
    pts = fixed_points(pts)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cloud = PointCloud.from_points(pts, _XYZI, (np.float32,) * 4)
    if encoding == "binary_compressed" and pts.shape[0] == 0:
        encoding = "binary"  # lzf cannot compress an empty buffer; an empty binary file is equivalent
    cloud.save(path, encoding=Encoding(encoding))
