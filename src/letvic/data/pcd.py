"""PCD point-cloud files (v0.7, as in V2X-Seq-SPD): read to and write from (N, 4) float32 arrays.

Parsing is delegated to ``pypcd4``; this module adds the SPD conventions: the fields are x, y, z
(metres) and intensity (0-255); rows with a non-finite x, y, z or intensity, or one beyond
``MAX_ABS_POINT_VALUE`` (1e6) in magnitude, are dropped, and a finite intensity outside
``INTENSITY_RANGE`` (0-255) is clipped into it (both counted by :func:`read_pcd_with_count`,
:func:`clean_points`); a missing intensity field reads as 0; a missing, truncated or corrupt file raises
:class:`letvic.errors.DataFormatError` naming the file, in one line. A header that does not describe
its body is corrupt too: ``WIDTH x HEIGHT`` other than ``POINTS``, a binary body holding more
(or fewer) rows than ``POINTS``, a compressed body shorter than its 8-byte size fields announce or
whose uncompressed size is not ``POINTS`` rows (bytes after the compressed block, which some writers
pad with, are ignored). Written points lie on the 1e-5 grid of :mod:`letvic.data.precision` (then float32).
"""

from __future__ import annotations

from pathlib import Path

import io
import struct
import warnings

import numpy as np

from letvic.data.precision import fixed_points
from letvic.errors import DataFormatError

#: PCD ``DATA`` encodings accepted by :func:`write_pcd` (all three are read).
PCD_ENCODINGS: tuple[str, ...] = ("ascii", "binary", "binary_compressed")

_XYZI = ("x", "y", "z", "intensity")

#: a point value beyond this magnitude (metres or intensity) is no measurement (a LiDAR sees < 1 km;
#: intensities are 0-255 or 0-1) and would overflow float32 sums in the model: its row is dropped and
#: counted as a non-finite one
MAX_ABS_POINT_VALUE: float = 1e6

#: the documented range of the intensity field: SPD's PCDs hold 0-255 (V2X-Sim's CARLA sweeps 0-1, inside
#: it). A finite intensity outside it (a 16-bit scale, a -1 "no intensity" sentinel) is clipped into it and
#: counted: the point's position is still a measurement, and the model never sees a feature scale it was not
#: trained on.
INTENSITY_RANGE: tuple[float, float] = (0.0, 255.0)


def clean_points(points: np.ndarray) -> tuple[np.ndarray, int, int]:
    """The reader rule of every sweep format, vectorised: drop rows, clip intensities.

    Args:
        points: (N, 4) float32 x, y, z (metres), intensity, as decoded.

    Returns:
        ``(points, dropped, clipped)``: the (M, 4) float32 points kept; ``dropped`` rows with a NaN / inf
        in any field or a value beyond ``MAX_ABS_POINT_VALUE`` in magnitude (removed); ``clipped`` rows
        kept whose intensity lay outside ``INTENSITY_RANGE`` (clipped into it, in place).
    """
    finite = (np.abs(points) <= MAX_ABS_POINT_VALUE).all(axis=1)  # False for NaN / inf too
    dropped = int(points.shape[0] - np.count_nonzero(finite))
    if dropped:
        points = points[finite]
    lo, hi = INTENSITY_RANGE
    intensity = points[:, 3]
    clipped = int(np.count_nonzero((intensity < lo) | (intensity > hi)))
    if clipped:
        np.clip(intensity, lo, hi, out=intensity)
    return points, dropped, clipped


def _one_line(exc: BaseException) -> str:
    """``Type: first line of the message`` (pypcd4 / pydantic errors run over many lines)."""
    text = str(exc).strip().splitlines()
    first = text[0] if text else ""
    return f"{type(exc).__name__}: {first[:200]}"


def _header(raw: bytes) -> tuple[list[str], int]:
    """The header lines (comments and blank lines skipped) and the offset of the first body byte: after
    the ``DATA`` line, or after the 10th header line, as pypcd4 reads."""
    pos, lines = 0, []
    while pos < len(raw):
        end = raw.find(b"\n", pos)
        end = len(raw) if end < 0 else end + 1
        line = raw[pos:end].decode("utf-8").strip()
        pos = end
        if not line or line.startswith("#"):
            continue
        lines.append(line)
        if line.startswith("DATA") or len(lines) >= 10:
            break
    return lines, pos


#: most values (sum of COUNT) a point may have: a larger header field is corrupt, not a point layout
_MAX_VALUES_PER_POINT = 4096

#: largest ratio of uncompressed to compressed size LZF can reach (a 3-byte back reference copies at most
#: 264 bytes; the bound is rounded up)
_LZF_MAX_RATIO = 100


def _check_body(path: Path, raw: bytes, meta, row: int, start: int) -> None:
    """Refuse a header that lies about its body (see the module docstring), before anything is decoded: a
    lying POINTS or size field must not make the decoder allocate for it."""
    points = int(meta.points)
    if points < 0:
        raise DataFormatError(path, f"PCD header has POINTS {points}", field="POINTS")
    if int(meta.width) * int(meta.height) != points:
        raise DataFormatError(path, f"PCD header has WIDTH {meta.width} x HEIGHT {meta.height} = "
                              f"{int(meta.width) * int(meta.height)}, but POINTS {points}", field="POINTS")
    if points == 0:
        return
    body = len(raw) - start
    encoding = str(getattr(meta.data, "value", meta.data))
    if encoding == "binary":
        if body < points * row:
            raise DataFormatError(path, f"PCD header promises {points} points but the file holds {body // row} "
                                  "(truncated?)", field="POINTS")
        if body - points * row >= row:
            raise DataFormatError(path, f"PCD header promises {points} points but the binary body holds "
                                  f"{body // row} rows ({body} bytes of {row}-byte rows)", field="POINTS")
    elif encoding != "ascii":  # binary_compressed
        if body < 8:
            raise DataFormatError(path, "compressed PCD body is shorter than its 8-byte size fields", field="DATA")
        compressed, uncompressed = struct.unpack("II", raw[start:start + 8])
        if uncompressed != points * row:
            raise DataFormatError(path, f"compressed PCD body unpacks to {uncompressed} bytes, but POINTS {points} "
                                  f"x {row}-byte rows need {points * row}", field="DATA")
        if body - 8 < compressed:
            raise DataFormatError(path, f"compressed PCD body holds {body - 8} bytes after its size fields, but "
                                  f"they announce {compressed} (truncated, or a wrong size field)", field="DATA")
        if uncompressed > _LZF_MAX_RATIO * compressed + 1024:
            raise DataFormatError(path, f"compressed PCD body of {compressed} bytes cannot unpack to {uncompressed}",
                                  field="DATA")


def read_pcd_with_count(path: str | Path) -> tuple[np.ndarray, int, int]:
    """Read a PCD file and report how many rows were dropped as non-finite and how many intensities clipped.

    Args:
        path: the ``.pcd`` file.

    Returns:
        ``(points, num_dropped, num_clipped)``: points (N, 4) float32 x, y, z (metres), intensity in
        ``INTENSITY_RANGE``; ``num_dropped`` the number of rows whose x, y, z or intensity was NaN / inf
        (or beyond ``MAX_ABS_POINT_VALUE``) and that were removed; ``num_clipped`` the number of kept
        rows whose intensity was outside ``INTENSITY_RANGE`` and was clipped into it (:func:`clean_points`).

    Raises:
        DataFormatError: the file is missing, has no x / y / z field, its header disagrees with its
            body, or its data section is truncated or cannot be decoded.
    """
    from pypcd4 import MetaData, PointCloud

    path = Path(path)
    if not path.is_file():
        raise DataFormatError(path, "point-cloud file does not exist")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DataFormatError(path, f"cannot read PCD file ({exc.strerror or exc})") from None
    try:
        lines, start = _header(raw)
        meta = MetaData.parse_header(lines)
        counts = [int(c) for c in meta.count]
        if min(counts, default=1) < 1 or sum(counts) > _MAX_VALUES_PER_POINT:
            raise DataFormatError(path, f"PCD header has COUNT {counts}; expected 1 to {_MAX_VALUES_PER_POINT} "
                                  "values per point", field="COUNT")
        row = meta.build_dtype().itemsize
    except DataFormatError:
        raise
    except Exception as exc:  # pypcd4 raises ValueError / KeyError / pydantic errors; UnicodeDecodeError
        raise DataFormatError(path, f"cannot parse PCD header ({_one_line(exc)})") from None
    _check_body(path, raw, meta, row, start)
    try:
        with warnings.catch_warnings():  # numpy's "loadtxt: input contained no data": the check below names it
            warnings.simplefilter("ignore")
            cloud = PointCloud.from_fileobj(io.BytesIO(raw))
    except Exception as exc:  # pypcd4 raises ValueError / RuntimeError / KeyError / pydantic / lzf errors
        raise DataFormatError(path, f"cannot parse PCD file ({_one_line(exc)})") from None
    expected = int(cloud.metadata.points)
    data = cloud.pc_data
    if data is not None and data.ndim == 0:  # np.loadtxt of a one-line ascii body
        data = data.reshape(1)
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
    return clean_points(out)


def read_pcd(path: str | Path) -> np.ndarray:
    """Read a PCD file as (N, 4) float32 x, y, z (metres), intensity, with non-finite rows dropped and
    intensities clipped into ``INTENSITY_RANGE``.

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
