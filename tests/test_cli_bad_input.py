"""Bad input at the command line (issue 18): each kind exits non-zero with one line that names the file,
the field or the flag - never a traceback, never a silently wrong answer, never a destroyed input.

Every test runs ``letvic.cli.main`` in-process on a copy of the bundled SPD fixture with one defect
planted, and checks the exit code, that stderr holds no traceback, and what the message names.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from letvic.cli import main

FIXTURE = Path(__file__).resolve().parent / "fixtures/spd_mini"


@pytest.fixture
def root(tmp_path) -> Path:
    """A writable copy of the SPD fixture."""
    out = tmp_path / "spd"
    shutil.copytree(FIXTURE, out)
    return out


def _load(path: Path):
    return json.loads(path.read_text(encoding="utf-8"))


def _dump(path: Path, obj) -> None:
    path.write_text(json.dumps(obj), encoding="utf-8")


def _fails(capsys, argv: list[str], *names: str, code: int = 1) -> str:
    """Run the CLI, assert exit ``code``, no traceback, a one-line error naming each of ``names``."""
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == code, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1, err
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


def _parse_fails(capsys, argv: list[str], *names: str) -> str:
    """An argparse refusal: exit 2 and a usage error naming the flag."""
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err
    line = err.strip().splitlines()[-1]
    for name in names:
        assert name in line, (name, line)
    return line


# ============================================================================ 1. non-finite values

def test_nan_intensity_drops_only_that_row(root, capsys):
    from letvic.data.pcd import read_pcd, write_pcd

    pcd = root / "vehicle-side/velodyne/000001.pcd"
    pts = read_pcd(pcd)
    pts[5, 3] = np.nan
    pts[9, 3] = np.inf
    write_pcd(pcd, pts)
    assert main(["inspect", str(root), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    frame = next(f for f in out["frames"] if f["vehicle_frame"] == "000001")
    assert frame["num_vehicle_points"] == len(pts) - 2 and out["stats"]["nan_points"] == 2


@pytest.mark.parametrize("value", ["nan", "inf", "1e999", True])
def test_non_finite_timestamp_names_the_row(root, capsys, value):
    info = root / "vehicle-side/data_info.json"
    rows = _load(info)
    rows[2]["pointcloud_timestamp"] = value
    _dump(info, rows)
    _fails(capsys, ["inspect", root], "data_info.json", "[2].pointcloud_timestamp")


@pytest.mark.parametrize("where", ["vehicle-side/calib/novatel_to_world/000000.json",
                                   "infrastructure-side/calib/virtuallidar_to_world/000500.json"])
def test_non_finite_calibration_names_the_file(root, capsys, where):
    path = root / where
    path.write_text(json.dumps({"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "translation": [[float("nan")], [0], [0]]}))
    _fails(capsys, ["inspect", root], Path(where).name, "translation")


def test_non_finite_label_names_the_field(root, capsys):
    path = root / "cooperative/label/000000.json"
    labels = _load(path)
    labels[0]["3d_location"]["y"] = float("inf")
    path.write_text(json.dumps(labels))
    _fails(capsys, ["inspect", root], "000000.json", "[0].3d_location.y")


# ============================================================================ 4. cross-file consistency

def test_duplicated_cooperative_entry(root, capsys):
    info = root / "cooperative/data_info.json"
    rows = _load(info)
    _dump(info, rows + [dict(rows[1])])
    _fails(capsys, ["inspect", root], "cooperative/data_info.json", "[7].vehicle_frame", "listed twice")


def test_cooperative_sequence_disagrees_with_vehicle_side(root, capsys):
    info = root / "cooperative/data_info.json"
    rows = _load(info)
    rows[4]["vehicle_sequence"] = "0000"  # a val frame claimed by the train sequence
    _dump(info, rows)
    _fails(capsys, ["inspect", root, "--split", "train"], "cooperative/data_info.json", "[4].vehicle_sequence", "0001")


def test_split_naming_a_missing_sequence(root, capsys):
    split = root / "cooperative-split-data-spd.json"
    obj = _load(split)
    obj["batch_split"]["val"] = ["0001", "0099"]
    _dump(split, obj)
    _fails(capsys, ["inspect", root, "--split", "val"], "cooperative-split-data-spd.json", "batch_split.val", "0099")


@pytest.mark.parametrize("value", [None, "", 7])
def test_null_path_field_names_the_row(root, capsys, value):
    info = root / "vehicle-side/data_info.json"
    rows = _load(info)
    rows[0]["pointcloud_path"] = value
    _dump(info, rows)
    line = _fails(capsys, ["inspect", root], "vehicle-side/data_info.json", "[0].pointcloud_path")
    assert "None" not in line.split(":")[0]


# ============================================================================ 7. time

def test_absurd_latency_is_an_error_naming_the_frames(root, capsys):
    info = root / "infrastructure-side/data_info.json"
    rows = _load(info)
    row = next(r for r in rows if r["frame_id"] == "000501")
    row["pointcloud_timestamp"] = str(int(row["pointcloud_timestamp"]) - 10**12)  # 1e6 s earlier
    _dump(info, rows)
    _fails(capsys, ["inspect", root], "000001", "000501", "pointcloud_timestamp")


def test_reversed_timestamps_are_counted(root, capsys, caplog):
    info = root / "infrastructure-side/data_info.json"
    rows = _load(info)
    row = next(r for r in rows if r["frame_id"] == "000501")
    row["pointcloud_timestamp"] = str(int(row["pointcloud_timestamp"]) + 300_000)  # 0.26 s after the vehicle's
    _dump(info, rows)
    with caplog.at_level("WARNING", logger="letvic.data"):
        assert main(["inspect", str(root), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["stats"]["negative_latency"] == 1
    frame = next(f for f in out["frames"] if f["vehicle_frame"] == "000001")
    assert frame["latency_s"] == pytest.approx(-0.26, abs=1e-6)
    assert any("000001" in r.getMessage() and "later" in r.getMessage() for r in caplog.records)


def test_valid_fixture_has_no_negative_latency(capsys):
    assert main(["inspect", str(FIXTURE), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["stats"]["negative_latency"] == 0
