"""PCD reading and writing: encodings, NaN rows, truncated and corrupt files."""

from __future__ import annotations

import numpy as np
import pytest

from letvic.data.pcd import PCD_ENCODINGS, read_pcd, read_pcd_with_count, write_pcd
from letvic.data.precision import fixed_points
from letvic.errors import DataFormatError


def _points(n: int = 200, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = rng.normal(0, 30, size=(n, 4)).astype(np.float32)
    pts[:, 3] = rng.integers(0, 256, n)
    return pts


@pytest.mark.parametrize("encoding", PCD_ENCODINGS)
def test_round_trip_each_encoding(tmp_path, encoding):
    pts = _points()
    path = tmp_path / f"c_{encoding}.pcd"
    write_pcd(path, pts, encoding)
    assert f"DATA {encoding}".encode() in path.read_bytes()[:400]
    got = read_pcd(path)
    assert got.dtype == np.float32 and got.shape == (200, 4)
    written = fixed_points(pts)  # the points on the 1e-5 grid of letvic.data.precision
    np.testing.assert_allclose(written, pts, rtol=0, atol=5e-6 + 8e-6)  # half a grid step + half a float32 step
    if encoding == "ascii":
        np.testing.assert_allclose(got, written, rtol=1e-6, atol=1e-4)
    else:
        np.testing.assert_array_equal(got, written)


def test_compressible_binary_compressed_is_smaller(tmp_path):
    pts = np.zeros((5000, 4), np.float32)
    pts[:, 0] = np.arange(5000) % 7
    write_pcd(tmp_path / "a.pcd", pts, "binary")
    write_pcd(tmp_path / "b.pcd", pts, "binary_compressed")
    assert (tmp_path / "b.pcd").stat().st_size < (tmp_path / "a.pcd").stat().st_size / 2
    np.testing.assert_array_equal(read_pcd(tmp_path / "b.pcd"), pts)


@pytest.mark.parametrize("encoding", PCD_ENCODINGS)
def test_nan_rows_dropped_and_counted(tmp_path, encoding):
    pts = _points(50)
    pts[3, 0] = np.nan
    pts[7, 2] = np.nan
    pts[9, 1] = np.inf
    pts[11, 3] = np.nan  # a NaN intensity drops its row too (issue 18: every field is checked)
    pts[13, 3] = -np.inf
    write_pcd(tmp_path / "n.pcd", pts, encoding)
    got, dropped, clipped = read_pcd_with_count(tmp_path / "n.pcd")
    assert dropped == 5 and clipped == 0
    keep = np.ones(50, bool)
    keep[[3, 7, 9, 11, 13]] = False
    np.testing.assert_allclose(got, pts[keep], rtol=1e-6, atol=1e-4)
    assert np.isfinite(got).all()


@pytest.mark.parametrize("encoding", PCD_ENCODINGS)
def test_empty_cloud(tmp_path, encoding):
    write_pcd(tmp_path / "e.pcd", np.zeros((0, 4)), encoding)
    assert read_pcd(tmp_path / "e.pcd").shape == (0, 4)


@pytest.mark.parametrize("encoding", ["binary", "ascii"])
@pytest.mark.parametrize("cut", [0.5, 0.999])
def test_truncated_file_names_the_file(tmp_path, encoding, cut):
    path = tmp_path / "t.pcd"
    write_pcd(path, _points(300), encoding)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * cut)])
    with pytest.raises(DataFormatError) as err:
        read_pcd(path)
    assert str(path) in str(err.value)


def test_truncated_binary_compressed(tmp_path):
    path = tmp_path / "t.pcd"
    pts = np.zeros((3000, 4), np.float32)
    pts[:, 1] = np.arange(3000) % 5
    write_pcd(path, pts, "binary_compressed")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 20])
    with pytest.raises(DataFormatError, match="t.pcd"):
        read_pcd(path)


def test_garbage_and_missing_file(tmp_path):
    bad = tmp_path / "g.pcd"
    bad.write_bytes(b"\x00\xff\xfe not a pcd")
    with pytest.raises(DataFormatError, match="g.pcd"):
        read_pcd(bad)
    with pytest.raises(DataFormatError, match="does not exist"):
        read_pcd(tmp_path / "absent.pcd")


def test_missing_intensity_reads_zero(tmp_path):
    path = tmp_path / "xyz.pcd"
    header = ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
              "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3\n4 5 6\n")
    path.write_text(header)
    np.testing.assert_array_equal(read_pcd(path), [[1, 2, 3, 0], [4, 5, 6, 0]])


def test_write_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="encoding"):
        write_pcd(tmp_path / "x.pcd", _points(3), "lzf")
    with pytest.raises(ValueError, match="N, 4"):
        write_pcd(tmp_path / "x.pcd", np.zeros((3, 3)))


# --------------------------------------------------------------------------- lying headers (issue 18, class 5)

def _with_header_field(data: bytes, key: bytes, value: bytes) -> bytes:
    """``data`` with the header line starting ``key`` replaced by ``key value``."""
    head, sep, body = data.partition(b"\nDATA ")
    lines = [(key + b" " + value) if line.startswith(key + b" ") else line for line in head.split(b"\n")]
    return b"\n".join(lines) + sep + body


@pytest.mark.parametrize("encoding", PCD_ENCODINGS)
def test_points_smaller_than_the_body_is_an_error(tmp_path, encoding):
    path = tmp_path / "lie.pcd"
    write_pcd(path, _points(150), encoding)
    data = _with_header_field(path.read_bytes(), b"POINTS", b"100")
    path.write_bytes(_with_header_field(data, b"WIDTH", b"100"))
    with pytest.raises(DataFormatError, match=r"lie\.pcd.*(POINTS|DATA)"):
        read_pcd(path)


@pytest.mark.parametrize("encoding", PCD_ENCODINGS)
def test_width_times_height_other_than_points_is_an_error(tmp_path, encoding):
    path = tmp_path / "wh.pcd"
    write_pcd(path, _points(40), encoding)
    path.write_bytes(_with_header_field(path.read_bytes(), b"WIDTH", b"39"))
    with pytest.raises(DataFormatError, match=r"wh\.pcd, field 'POINTS': .*WIDTH 39 x HEIGHT 1 = 39, but POINTS 40"):
        read_pcd(path)


def test_wrong_compressed_size_field_is_an_error(tmp_path):
    import struct

    path = tmp_path / "cs.pcd"
    write_pcd(path, _points(300), "binary_compressed")
    data = path.read_bytes()
    start = data.index(b"DATA binary_compressed\n") + len(b"DATA binary_compressed\n")
    compressed, uncompressed = struct.unpack("II", data[start:start + 8])
    for fields in ((compressed - 40, uncompressed), (compressed, uncompressed + 16)):
        path.write_bytes(data[:start] + struct.pack("II", *fields) + data[start + 8:])
        with pytest.raises(DataFormatError, match=r"cs\.pcd"):
            read_pcd(path)
    path.write_bytes(data[:start] + struct.pack("II", compressed + 40, uncompressed) + data[start + 8:])
    with pytest.raises(DataFormatError, match=r"cs\.pcd, field 'DATA': .*announce"):  # a size field beyond the body
        read_pcd(path)
    path.write_bytes(data + b"\x00" * 64)  # padding after the compressed block (some writers) is ignored
    np.testing.assert_allclose(read_pcd(path), _points(300), rtol=1e-6, atol=1e-4)


def test_a_valid_file_with_a_trailing_newline_still_reads(tmp_path):
    path = tmp_path / "nl.pcd"
    pts = _points(20)
    write_pcd(path, pts, "binary")
    path.write_bytes(path.read_bytes() + b"\n")
    assert read_pcd(path).shape == (20, 4)


def test_parse_errors_are_one_line(tmp_path):
    path = tmp_path / "h.pcd"
    path.write_text("VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\n"
                    "POINTS 1\nDATA ascii\n1 2 3\n")
    with pytest.raises(DataFormatError) as err:
        read_pcd(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


@pytest.mark.parametrize("field, value", [(b"COUNT", b"1 1 1 99999999"), (b"POINTS", b"4294967295"),
                                          (b"WIDTH", b"4294967295")])
def test_huge_header_fields_are_refused_without_allocating(tmp_path, field, value):
    """A lying COUNT / POINTS must not make the decoder build 1e8 fields or allocate for 4e9 points."""
    import time

    path = tmp_path / "huge.pcd"
    write_pcd(path, _points(30), "binary_compressed")
    data = _with_header_field(path.read_bytes(), field, value)
    if field == b"POINTS":
        data = _with_header_field(data, b"WIDTH", value)
    path.write_bytes(data)
    start = time.perf_counter()
    with pytest.raises(DataFormatError, match=r"huge\.pcd, field '(COUNT|POINTS|DATA)'"):
        read_pcd(path)
    assert time.perf_counter() - start < 5.0


def test_a_one_point_ascii_file_reads(tmp_path):
    path = tmp_path / "one.pcd"
    write_pcd(path, _points(1), "ascii")
    assert read_pcd(path).shape == (1, 4)
    data = path.read_bytes().rstrip(b"\n")  # and without its last newline
    path.write_bytes(data)
    assert read_pcd(path).shape == (1, 4)


def test_absurd_point_values_are_dropped_and_counted(tmp_path):
    """A finite value no LiDAR measures (1e30 intensity) would overflow float32 sums in the model."""
    pts = _points(20)
    pts[2, 3] = 1e30
    pts[4, 0] = -3e7
    write_pcd(tmp_path / "a.pcd", pts)
    got, dropped, _ = read_pcd_with_count(tmp_path / "a.pcd")
    assert dropped == 2 and got.shape == (18, 4) and np.abs(got).max() < 1e6


@pytest.mark.parametrize("encoding", PCD_ENCODINGS)
def test_intensity_outside_0_255_is_clipped_and_counted(tmp_path, encoding):
    """The position is still a measurement: the row is kept, its intensity clipped into 0-255."""
    pts = _points(30)
    pts[1, 3], pts[3, 3], pts[5, 3] = 256.0, -1.0, 65535.0
    pts[7, 3] = 2e6  # beyond MAX_ABS_POINT_VALUE: no measurement, the row is dropped
    write_pcd(tmp_path / "i.pcd", pts, encoding)
    got, dropped, clipped = read_pcd_with_count(tmp_path / "i.pcd")
    assert dropped == 1 and clipped == 3 and got.shape == (29, 4)
    keep = np.ones(30, bool)
    keep[7] = False
    want = pts[keep].copy()
    want[:, 3] = np.clip(want[:, 3], 0, 255)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-4)
    assert got[:, 3].min() >= 0 and got[:, 3].max() <= 255


def test_clean_points_keeps_the_fast_path_untouched():
    from letvic.data.pcd import clean_points

    pts = _points(1000)
    out, dropped, clipped = clean_points(pts.copy())
    assert (dropped, clipped) == (0, 0)
    np.testing.assert_array_equal(out, pts)
