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


def test_intensity_outside_0_255_is_clipped_and_counted(root, capsys, caplog):
    from letvic.data.pcd import read_pcd, write_pcd

    pcd = root / "vehicle-side/velodyne/000001.pcd"
    pts = read_pcd(pcd)
    pts[5, 3], pts[9, 3] = 4000.0, -1.0
    write_pcd(pcd, pts)
    with caplog.at_level("WARNING", logger="letvic.data"):
        assert main(["inspect", str(root), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    frame = next(f for f in out["frames"] if f["vehicle_frame"] == "000001")
    assert frame["num_vehicle_points"] == len(pts)  # kept: the positions are measurements
    assert out["stats"]["intensity_out_of_range"] == 2 and out["stats"]["nan_points"] == 0
    assert any("000001.pcd" in r.getMessage() and "2 point intensities" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("edit", [lambda o: o["3d_dimensions"].update(l=80.0),
                                  lambda o: o["3d_dimensions"].update(h=1e4),
                                  lambda o: o["3d_location"].update(x=5e4)])
def test_implausible_label_box_is_dropped_and_counted(root, capsys, caplog, edit):
    assert main(["inspect", str(root), "--json"]) == 0
    before = json.loads(capsys.readouterr().out)
    path = root / "cooperative/label/000000.json"
    labels = _load(path)
    edit(labels[0])
    _dump(path, labels)
    with caplog.at_level("WARNING", logger="letvic.data"):
        assert main(["inspect", str(root), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["stats"]["implausible_boxes"] == 1
    assert out["frames"][0]["num_gt"] == before["frames"][0]["num_gt"] - 1
    assert sum(out["classes"].values()) == sum(before["classes"].values()) - 1
    assert any("000000.json" in r.getMessage() and "[0]" in r.getMessage() and "beyond" in r.getMessage()
               for r in caplog.records)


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


@pytest.mark.parametrize("row, claimed, split", [(4, "0000", "train"),  # a val frame claimed by the train sequence
                                                 (0, "0001", "train"),  # a train frame moved out of train
                                                 (0, "0001", "val")])  # ... and into val
def test_cooperative_sequence_disagrees_with_vehicle_side(root, capsys, row, claimed, split):
    info = root / "cooperative/data_info.json"
    rows = _load(info)
    actual = rows[row]["vehicle_sequence"]
    rows[row]["vehicle_sequence"] = claimed
    _dump(info, rows)
    _fails(capsys, ["inspect", root, "--split", split], "cooperative/data_info.json", f"[{row}].vehicle_sequence",
           f"sequence {actual}")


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


# ---------------------------------------------------------------------------- numeric flags and --set values

@pytest.mark.parametrize("argv, flag", [
    (["simulate", "{tmp}/s", "--seconds", "nan"], "--seconds"),
    (["simulate", "{tmp}/s", "--seconds", "-1"], "--seconds"),
    (["simulate", "{tmp}/s", "--frame-rate", "inf"], "--frame-rate"),
    (["simulate", "{tmp}/s", "--sequences", "0"], "--sequences"),
    (["simulate", "{tmp}/s", "--system-error-fraction", "2"], "--system-error-fraction"),
    (["simulate", "{tmp}/s", "--infra-drop-rate", "nan"], "--infra-drop-rate"),
    (["simulate", "{tmp}/s", "--seed", "-3"], "--seed"),
    (["simulate", "{tmp}/s", "--vehicle-beams", "0"], "--vehicle-beams"),
    (["show", "{fixture}", "--frame", "0", "--extent", "nan"], "--extent"),
    (["show", "{fixture}", "--frame", "0", "--extent", "-5"], "--extent"),
    (["model-info", "--points", "-1"], "--points"),
    (["baseline", "--detector", "x", "--data", "{fixture}", "--out", "{tmp}/o.json", "--min-score", "nan"], "--min-score"),
    (["baseline", "--detector", "x", "--data", "{fixture}", "--out", "{tmp}/o.json", "--min-score", "1.5"], "--min-score"),
    (["evaluate", "--data", "{fixture}", "--results", "r.json", "--workers", "0"], "--workers"),
    (["track", "--checkpoint", "c", "--data", "{fixture}", "--out", "{tmp}/o.json", "--latency-frames", "-1"],
     "--latency-frames"),
    (["inspect", "{fixture}", "--latency-frames", "-2"], "--latency-frames"),
    (["train", "--data", "{fixture}", "--stop-after", "-1"], "--stop-after"),
    (["benchmark", "--budget-min", "nan"], "--budget-min"),
])
def test_numeric_flag_out_of_range_is_refused(tmp_path, capsys, argv, flag):
    argv = [a.format(tmp=tmp_path, fixture=FIXTURE) for a in argv]
    line = _parse_fails(capsys, argv, f"argument {flag}", "expected")
    assert "got" in line


@pytest.mark.parametrize("flags, named", [
    (["--seconds", "1e9"], "seconds must be in (0, 600]"),  # finite, but 2e10 traffic steps
    (["--frame-rate", "1e6"], "frame_rate_hz"),
    (["--vehicle-beams", "100000"], "vehicle_lidar.beams"),
    (["--sequences", "1000000"], "sequences"),
])
def test_simulate_values_beyond_the_simulator_are_named(tmp_path, capsys, flags, named):
    _fails(capsys, ["simulate", tmp_path / "s", *flags], named)
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN"])
def test_set_non_finite_value_is_refused(tmp_path, capsys, value):
    _fails(capsys, ["train", "--data", FIXTURE, "--out", tmp_path / "r", "--preset", "tiny",
                    "--set", f"optim.lr={value}"], "--set optim.lr", "finite")
    assert not (tmp_path / "r" / "config.json").exists()


# ============================================================================ checkpoints

@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """A randomly initialised tiny LET-VIC checkpoint (valid: tracking with it works)."""
    import torch

    from letvic.engine.checkpoint import save_weights
    from letvic.models.config import preset
    from letvic.models.letvic import LETVIC
    from letvic.overrides import to_dict

    torch.manual_seed(0)
    cfg = preset("tiny")
    path = tmp_path_factory.mktemp("ckpt") / "tiny.safetensors"
    save_weights(path, LETVIC(cfg).state_dict(), {"model": to_dict(cfg), "step": 0, "preset": "tiny"})
    return path


def _edited_checkpoint(src: Path, dst: Path, edit) -> Path:
    from letvic.engine.checkpoint import load_weights, save_weights

    tensors, meta = load_weights(src)
    edit(tensors)
    save_weights(dst, tensors, meta)
    return dst


def _first_float_tensor(tensors) -> str:
    return next(k for k, v in tensors.items() if v.is_floating_point() and v.numel() > 1)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_checkpoint_with_non_finite_weights_is_refused(tmp_path, capsys, tiny_checkpoint, bad):
    name = {}

    def poison(t):
        name["k"] = _first_float_tensor(t)
        t[name["k"]].view(-1)[3] = bad

    ckpt = _edited_checkpoint(tiny_checkpoint, tmp_path / "nan.safetensors", poison)
    _fails(capsys, ["track", "--checkpoint", ckpt, "--data", FIXTURE, "--out", tmp_path / "t.json", "--no-progress"],
           "nan.safetensors", name["k"], "NaN / inf")
    assert not (tmp_path / "t.json").exists()


def test_checkpoint_with_a_missing_tensor_names_it(tmp_path, capsys, tiny_checkpoint):
    name = {}

    def drop(t):
        name["k"] = _first_float_tensor(t)
        del t[name["k"]]

    ckpt = _edited_checkpoint(tiny_checkpoint, tmp_path / "m.safetensors", drop)
    _fails(capsys, ["track", "--checkpoint", ckpt, "--data", FIXTURE, "--out", tmp_path / "t.json"],
           "m.safetensors", name["k"], "missing")


def test_checkpoint_with_a_mis_shaped_tensor_names_it(tmp_path, capsys, tiny_checkpoint):
    import torch

    name = {}

    def reshape(t):
        name["k"] = _first_float_tensor(t)
        t[name["k"]] = torch.zeros(3, 1, 2)

    ckpt = _edited_checkpoint(tiny_checkpoint, tmp_path / "s.safetensors", reshape)
    _fails(capsys, ["track", "--checkpoint", ckpt, "--data", FIXTURE, "--out", tmp_path / "t.json"],
           "s.safetensors", name["k"], "(3, 1, 2)")


def test_checkpoint_with_an_unexpected_tensor_names_it(tmp_path, capsys, tiny_checkpoint):
    import torch

    ckpt = _edited_checkpoint(tiny_checkpoint, tmp_path / "u.safetensors",
                              lambda t: t.__setitem__("stray.weight", torch.zeros(2)))
    _fails(capsys, ["track", "--checkpoint", ckpt, "--data", FIXTURE, "--out", tmp_path / "t.json"],
           "u.safetensors", "stray.weight")


def test_garbage_checkpoint_is_one_line(tmp_path, capsys):
    ckpt = tmp_path / "g.safetensors"
    ckpt.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{\"a\": [1, 2" + b"\x00" * 40)
    _fails(capsys, ["track", "--checkpoint", ckpt, "--data", FIXTURE, "--out", tmp_path / "t.json"], "g.safetensors")


def test_set_non_finite_tracking_value_is_refused(tmp_path, capsys, tiny_checkpoint):
    _fails(capsys, ["track", "--checkpoint", tiny_checkpoint, "--data", FIXTURE, "--out", tmp_path / "t.json",
                    "--set", "tracking.birth_score=nan"], "tracking.birth_score", "finite")


# ============================================================================ 3. devices and output paths

@pytest.mark.parametrize("device", ["gpu0", "mps", "cuda:99", "cuda"])
def test_bad_device_names_the_flag(tmp_path, capsys, tiny_checkpoint, device):
    import torch

    if device == "cuda" and torch.cuda.is_available():
        pytest.skip("CUDA is available here")
    _fails(capsys, ["track", "--checkpoint", tiny_checkpoint, "--data", FIXTURE, "--out", tmp_path / "t.json",
                    "--device", device], "--device", repr(device))


def test_output_under_a_regular_file(tmp_path, capsys, tiny_checkpoint):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    _fails(capsys, ["track", "--checkpoint", tiny_checkpoint, "--data", FIXTURE, "--out", blocker / "t.json"],
           "--out", "is a file, not a folder")
    _fails(capsys, ["evaluate", "--data", FIXTURE, "--results", tmp_path / "r.json", "--out", blocker / "m"],
           "--out", str(blocker))
    _fails(capsys, ["show", FIXTURE, "--frame", "0", "--out", blocker / "b.png"], "--out", str(blocker))
    _fails(capsys, ["simulate", blocker / "sim", "--no-progress"], str(blocker), "is a file")
    _fails(capsys, ["simulate", blocker, "--no-progress"], "OUT", "is a file")
    _fails(capsys, ["train", "--data", FIXTURE, "--out", blocker / "run"], "--out", str(blocker))
    assert blocker.read_text() == "x"


def test_output_file_that_is_a_folder(tmp_path, capsys, tiny_checkpoint):
    (tmp_path / "t.json").mkdir()
    _fails(capsys, ["track", "--checkpoint", tiny_checkpoint, "--data", FIXTURE, "--out", tmp_path / "t.json"],
           "--out", "is a folder")


def test_output_onto_the_checkpoint_is_refused(tmp_path, capsys, tiny_checkpoint):
    ckpt = tmp_path / "c.json"
    shutil.copy(tiny_checkpoint, ckpt)
    before = ckpt.read_bytes()
    _fails(capsys, ["track", "--checkpoint", ckpt, "--data", FIXTURE, "--out", ckpt], "--out", "input")
    assert ckpt.read_bytes() == before


@pytest.mark.parametrize("code", ["ENOSPC", "EDQUOT", "EROFS", "EACCES"])
def test_a_full_disk_is_one_line(capsys, monkeypatch, code):
    import errno

    import letvic.commands.inspect as command

    def full(args):
        raise OSError(getattr(errno, code), "No space left on device", "/data/out/metrics.json")

    monkeypatch.setattr(command, "run", full)
    _fails(capsys, ["inspect", FIXTURE], "/data/out/metrics.json", "No space left")


def test_an_unexpected_os_error_keeps_its_traceback(monkeypatch):
    import errno

    import letvic.commands.inspect as command

    def broken(args):
        raise OSError(errno.EIO, "Input/output error", "/x")

    monkeypatch.setattr(command, "run", broken)
    with pytest.raises(OSError, match="Input/output"):
        main(["inspect", str(FIXTURE)])


# ============================================================================ 2. data loss

def test_evaluate_never_overwrites_its_results_file(tmp_path, capsys):
    results = tmp_path / "run" / "metrics.json"
    results.parent.mkdir()
    results.write_text(json.dumps({"meta": {}, "results": {}}))
    before = results.read_bytes()
    _fails(capsys, ["evaluate", "--data", FIXTURE, "--results", results, "--out", results.parent], "--out", "input")
    assert results.read_bytes() == before
    # without --out the metrics go to NAME.metrics.json beside it (never over a suite's own metrics.json)
    suite_metrics = tmp_path / "run" / "tracking.json"
    suite_metrics.write_text(json.dumps({"meta": {}, "results": {}}))
    assert main(["evaluate", "--data", str(FIXTURE), "--results", str(suite_metrics)]) == 0
    assert (tmp_path / "run" / "tracking.metrics.json").is_file() and results.read_bytes() == before
    # with another --out it evaluates and writes there
    assert main(["evaluate", "--data", str(FIXTURE), "--results", str(results), "--out", str(tmp_path / "m")]) == 0
    assert (tmp_path / "m" / "metrics.json").is_file() and results.read_bytes() == before


def test_evaluate_over_zero_frames_is_an_error(tmp_path, capsys):
    results = tmp_path / "r.json"
    results.write_text(json.dumps({"meta": {}, "results": {}}))
    _fails(capsys, ["evaluate", "--data", FIXTURE, "--split", "test", "--results", results],
           "split 'test'", "no frames")
    assert not (tmp_path / "metrics.json").exists()


def test_simulate_into_a_non_empty_folder_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    argv = ["simulate", out, "--sequences", "1", "--seconds", "0.3", "--no-progress"]
    _fails(capsys, argv, str(out), "--overwrite")
    assert (out / "keep.txt").read_text() == "mine" and len(list(out.iterdir())) == 1
    assert main([str(a) for a in argv] + ["--overwrite"]) == 0
    capsys.readouterr()
    assert not (out / "keep.txt").exists()  # replaced whole, not mixed
    assert (out / "cooperative" / "data_info.json").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["sim"]  # no temporary left beside it
    # an empty existing folder is fine without --overwrite
    (tmp_path / "empty").mkdir()
    assert main(["simulate", str(tmp_path / "empty"), "--sequences", "1", "--seconds", "0.3", "--no-progress"]) == 0


def test_simulate_onto_the_current_folder_is_refused(tmp_path, capsys, monkeypatch):
    (tmp_path / "mine.txt").write_text("x")
    monkeypatch.chdir(tmp_path)
    _fails(capsys, ["simulate", ".", "--overwrite", "--no-progress"], "current folder")
    _fails(capsys, ["simulate", "..", "--overwrite", "--no-progress"], "current folder")
    assert (tmp_path / "mine.txt").read_text() == "x"


def test_a_failed_simulate_leaves_no_folder(tmp_path, capsys):
    # a config the simulator refuses once it starts: too many frames for SPD's 6-digit ids
    _fails(capsys, ["simulate", tmp_path / "sim", "--sequences", "5000", "--seconds", "500", "--no-progress"],
           "6-digit")
    assert list(tmp_path.iterdir()) == []


def test_paired_results_are_written_together(tmp_path):
    from letvic.commands.track import detection_path, write_result_pair
    from letvic.eval.results import Results, ResultKind, SampleBoxes
    from letvic.geometry.boxes import Boxes3D

    good = Results(ResultKind.TRACKING)
    boxes = Boxes3D(np.full((1, 3), np.nan), np.ones((1, 3)), np.zeros(1), np.zeros((1, 2)), "world")
    bad = Results(ResultKind.DETECTION, {"000010": SampleBoxes("000010", boxes, ["car"], np.ones(1))})
    out = tmp_path / "t.json"
    out.write_text("old tracking")
    with pytest.raises(ValueError):
        write_result_pair(out, good, bad)  # the detection twin cannot be written (NaN)
    assert out.read_text() == "old tracking" and not detection_path(out).exists()
    assert [p.name for p in tmp_path.iterdir()] == ["t.json"]  # no temporaries left
    write_result_pair(out, good, Results(ResultKind.DETECTION))
    assert json.loads(out.read_text())["results"] == {} and detection_path(out).is_file()


# ============================================================================ JSON that is not JSON text

@pytest.mark.parametrize("content", [b"\xff\xfe[{}]", b"[" * 200_000 + b"]" * 200_000, b'{"a": ' * 100_000])
def test_data_info_not_utf8_or_absurdly_nested(root, capsys, content):
    info = root / "vehicle-side/data_info.json"
    info.write_bytes(content)
    _fails(capsys, ["inspect", root], "vehicle-side/data_info.json")


@pytest.mark.parametrize("content", [b"\xff\xfe{}", b"[" * 200_000 + b"]" * 200_000, b'{"results": ' * 100_000])
def test_results_not_utf8_or_absurdly_nested(tmp_path, capsys, content):
    results = tmp_path / "r.json"
    results.write_bytes(content)
    _fails(capsys, ["evaluate", "--data", FIXTURE, "--results", results, "--out", tmp_path / "m"], "r.json")


def test_split_file_not_utf8(root, capsys):
    (root / "cooperative-split-data-spd.json").write_bytes(b"\x80\x81")
    _fails(capsys, ["inspect", root, "--split", "val"], "cooperative-split-data-spd.json", "UTF-8")


# ============================================================================ 6. results semantics

def _one_box_results(score: float, rotation=(1.0, 0.0, 0.0, 0.0)) -> dict:
    entry = {"sample_token": "000010", "translation": [1.0, 2.0, 0.5], "size": [1.9, 4.5, 1.6],
             "rotation": list(rotation), "velocity": [0.0, 0.0], "tracking_id": "1", "tracking_name": "car",
             "tracking_score": score}
    return {"meta": {}, "results": {"000010": [entry]}}


@pytest.mark.parametrize("score", [1.5, -0.01, 1e9])
def test_scores_outside_unit_interval_are_refused(tmp_path, capsys, score):
    results = tmp_path / "r.json"
    results.write_text(json.dumps(_one_box_results(score)))
    _fails(capsys, ["evaluate", "--data", FIXTURE, "--results", results, "--out", tmp_path / "m"],
           "r.json", "results['000010'][0]", "tracking_score", "[0, 1]")


def test_non_unit_quaternions_are_normalised_and_counted(tmp_path, caplog):
    from letvic.eval.results import parse_results, quaternion_to_yaw

    yaw = 0.7
    unit = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    scaled = tuple(3.0 * v for v in unit)
    with caplog.at_level("WARNING", logger="letvic.eval"):
        got = parse_results(_one_box_results(0.5, scaled), tmp_path / "r.json")
    assert got.normalised_quaternions == 1
    assert float(got.samples["000010"].boxes.yaw[0]) == pytest.approx(yaw, abs=1e-12)
    assert float(quaternion_to_yaw(np.array([scaled]))[0]) != pytest.approx(yaw, abs=1e-3)  # what it would have read
    assert any("r.json" in r.getMessage() and "normalised" in r.getMessage() for r in caplog.records)
    # unit quaternions (to the written 1e-10) are taken as they are, uncounted
    assert parse_results(_one_box_results(0.5, unit), tmp_path / "r.json").normalised_quaternions == 0


@pytest.mark.parametrize("setting, names", [
    ("optim.lr=-1", ["optim.lr", ">= 0"]),
    ("optim.grad_clip=-0.5", ["optim.grad_clip"]),
    ("optim.warmup_iters=-3", ["optim.warmup_iters"]),
    ("checkpoint_every=0", ["checkpoint_every", ">= 1"]),
    ("log_every=-1", ["log_every"]),
    ("num_workers=-2", ["num_workers"]),
    ("time_budget_s=-5", ["time_budget_s"]),
])
def test_set_value_out_of_range_is_refused(tmp_path, capsys, setting, names):
    _fails(capsys, ["train", "--data", FIXTURE, "--out", tmp_path / "r", "--preset", "tiny", "--set", setting], *names)
    assert not (tmp_path / "r" / "config.json").exists()


@pytest.mark.parametrize("setting", ["tracking.birth_score=1.5", "tracking.report_score=-0.1",
                                     "tracking.max_misses=-1", "tracking.duplicate_radius=-2"])
def test_set_tracking_value_out_of_range_is_refused(tmp_path, capsys, tiny_checkpoint, setting):
    _fails(capsys, ["track", "--checkpoint", tiny_checkpoint, "--data", FIXTURE, "--out", tmp_path / "t.json",
                    "--set", setting], "--set " + setting.split("=")[0], "expected a value")


@pytest.mark.parametrize("command", ["demo", "benchmark"])
def test_long_commands_check_their_output_folder_first(tmp_path, capsys, command):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    _fails(capsys, [command, "--out", blocker / "out"], "--out", "is a file, not a folder")
    _fails(capsys, [command, "--out", blocker], "--out", "is a file, not a folder")
    assert blocker.read_text() == "x"


@pytest.mark.parametrize("edit, names", [
    (lambda m: m["vehicle_pillars"].__setitem__("max_points_per_pillar", None), ["max_points_per_pillar", "None"]),
    (lambda m: m["tracking"].__setitem__("birth_score", "high"), ["birth_score", "'high'"]),
    (lambda m: m.__setitem__("encoder", 3), ["encoder"]),
    (lambda m: m.__setitem__("use_infrastructure", 1), ["use_infrastructure"]),
    (lambda m: m["decoder"].__setitem__("num_queries", -3), []),  # parses, but does not build / fit
])
def test_checkpoint_with_a_bad_model_configuration_names_it(tmp_path, capsys, tiny_checkpoint, edit, names):
    from letvic.engine.checkpoint import load_weights, save_weights

    tensors, meta = load_weights(tiny_checkpoint)
    edit(meta["model"])
    ckpt = tmp_path / "cfg.safetensors"
    save_weights(ckpt, tensors, meta)
    _fails(capsys, ["track", "--checkpoint", ckpt, "--data", FIXTURE, "--out", tmp_path / "t.json"],
           "cfg.safetensors", "metadata.letvic.model", *names)


@pytest.mark.parametrize("value", [9223372036854775296 * 4, "inf", float("nan")])
def test_huge_informational_label_state_does_not_crash(root, capsys, value):
    """Found by the fuzz tests: an occluded / truncated state beyond int64 overflowed numpy."""
    path = root / "cooperative/label/000001.json"
    labels = _load(path)
    labels[0]["truncated_state"] = value
    path.write_text(json.dumps(labels))
    assert main(["inspect", str(root), "--json"]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("where, key, named", [("cooperative/data_info.json", "vehicle_frame", "data_info.json"),
                                               ("vehicle-side/data_info.json", "pointcloud_path", "vehicle-side/00")])
def test_line_breaks_in_names_keep_the_error_one_line(root, capsys, where, key, named):
    """Found by the fuzz tests: an id or path with a line break split the message."""
    info = root / where
    rows = _load(info)
    rows[0][key] = "00\n01"
    _dump(info, rows)
    line = _fails(capsys, ["inspect", root], named)
    assert "00\\n01" in line


# ============================================================================ 5. lying PCD headers, at the CLI

@pytest.mark.parametrize("field, value, named", [(b"POINTS", b"1000", "POINTS"), (b"WIDTH", b"1559", "POINTS"),
                                                 (b"COUNT", b"1 1 1 99999999", "COUNT")])
def test_lying_pcd_header_is_a_named_error(root, capsys, field, value, named):
    pcd = root / "vehicle-side/velodyne/000002.pcd"
    head, sep, body = pcd.read_bytes().partition(b"\nDATA ")
    lines = [(field + b" " + value) if line.startswith(field + b" ") else line for line in head.split(b"\n")]
    if field == b"POINTS":
        lines = [b"WIDTH 1000" if line.startswith(b"WIDTH ") else line for line in lines]
    pcd.write_bytes(b"\n".join(lines) + sep + body)
    _fails(capsys, ["show", root, "--frame", "2", "--out", root.parent / "b.png"], "000002.pcd", f"field '{named}'")


def test_tracking_zero_frames_is_an_error(tmp_path, capsys, tiny_checkpoint):
    _fails(capsys, ["track", "--checkpoint", tiny_checkpoint, "--data", FIXTURE, "--split", "test",
                    "--out", tmp_path / "t.json"], "split 'test'", "no frames")
    assert not (tmp_path / "t.json").exists()


@pytest.mark.parametrize("shift_us, kind", [(-250_000, "earlier"), (-100_000, "equal")])
def test_vehicle_timestamps_out_of_order_are_counted(root, capsys, caplog, shift_us, kind):
    info = root / "vehicle-side/data_info.json"
    rows = _load(info)
    row = next(r for r in rows if r["frame_id"] == "000002")  # 0.1 s after 000001
    row["pointcloud_timestamp"] = str(int(row["pointcloud_timestamp"]) + shift_us)
    _dump(info, rows)
    with caplog.at_level("WARNING", logger="letvic.data"):
        assert main(["inspect", str(root), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["stats"]["non_increasing_timestamps"] == 1
    assert any("000002" in r.getMessage() and "not after" in r.getMessage() for r in caplog.records)
    assert main(["inspect", str(FIXTURE), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["stats"]["non_increasing_timestamps"] == 0


def test_train_set_tracking_value_out_of_range_is_refused(tmp_path, capsys):
    _fails(capsys, ["train", "--data", FIXTURE, "--out", tmp_path / "r", "--preset", "tiny",
                    "--set", "model.tracking.birth_score=2"], "model.tracking.birth_score", "[0, 1]")


@pytest.mark.parametrize("setting, names", [
    ("model.encoder.num_layers=-1", ("model.encoder.num_layers", ">= 1")),
    ("model.decoder.num_queries=0", ("model.decoder.num_queries", ">= 1")),
    ("model.vehicle_pillars.pillar_size=[0,0.8]", ("model.vehicle_pillars.pillar_size", "> 0")),
    ("model.trunk.stage_layers=[1,0,2]", ("model.trunk.stage_layers", ">= 1")),
    ("model.encoder.dropout=1.5", ("model.encoder.dropout", "[0, 1)")),
    ("model.loss.cls_weight=-2", ("model.loss.cls_weight", ">= 0")),
    ("model.encoder.bev_range=[51.2,-51.2,-5,-51.2,51.2,3]", ("model.encoder.bev_range", "max")),
])
def test_train_set_model_size_out_of_range_is_refused(tmp_path, capsys, setting, names):
    _fails(capsys, ["train", "--data", FIXTURE, "--out", tmp_path / "r", "--preset", "tiny", "--set", setting], *names)
    assert not (tmp_path / "r" / "last.safetensors").exists()


@pytest.mark.parametrize("setting, names", [
    ("pointpillars.vehicle_pillars.pillar_size=[0,1.6]", ("pointpillars.vehicle_pillars.pillar_size", "> 0")),
    ("pointpillars.vehicle_pillars.point_cloud_range=[-50.4,-51.2,-5,50.4,51.2,3]",
     ("pointpillars.vehicle_pillars", "x extent", "multiple")),
    ("pointpillars.trunk.stage_layers=[1,0,2]", ("pointpillars.trunk.stage_layers", ">= 1")),
    ("pointpillars.loss.focal_alpha=1.5", ("pointpillars.loss.focal_alpha", "[0, 1]")),
    ("pointpillars.loss.box_weight=-2", ("pointpillars.loss.box_weight", ">= 0")),
    ("pointpillars.score_threshold=2", ("pointpillars.score_threshold", "[0, 1]")),
])
def test_train_set_pointpillars_value_out_of_range_is_refused(tmp_path, capsys, setting, names):
    _fails(capsys, ["train", "--model", "pointpillars", "--data", FIXTURE, "--out", tmp_path / "r", "--preset", "tiny",
                    "--set", setting], *names)
    assert not (tmp_path / "r" / "last.safetensors").exists()


@pytest.mark.parametrize("section, key, value", [("loss", "box_weight", -1.0), ("score_threshold", None, 3.0),
                                                ("vehicle_pillars", "pillar_size", [0.0, 0.8])])
def test_pointpillars_checkpoint_with_an_out_of_range_configuration_is_refused(tmp_path, capsys, section, key, value):
    from letvic.engine.checkpoint import load_weights, save_weights

    src = Path(__file__).resolve().parents[1] / "src/letvic/assets/models/pointpillars_small_vehicle.safetensors"
    tensors, meta = load_weights(src)
    if key is None:
        meta["pointpillars"][section] = value
    else:
        meta["pointpillars"][section][key] = value
    save_weights(tmp_path / "pp.safetensors", tensors, meta)
    named = f"pointpillars.{section}" + (f".{key}" if key else "")
    _fails(capsys, ["baseline", "--detector", tmp_path / "pp.safetensors", "--data", FIXTURE, "--out", tmp_path / "o.json",
                    "--no-progress"], "pp.safetensors", "metadata.letvic.pointpillars", named)
    assert not (tmp_path / "o.json").exists()


def test_model_sizes_that_may_be_zero_are_accepted():
    from dataclasses import replace

    from letvic.models.config import check_model_ranges, tiny

    cfg = tiny()
    check_model_ranges(replace(cfg, trunk=replace(cfg.trunk, extra_levels=0),
                               decoder=replace(cfg.decoder, memory_bank_len=0)))


@pytest.mark.parametrize("key, value", [("infrastructure_frame", {"id": 1}), ("vehicle_frame", None),
                                        ("vehicle_sequence", [0]), ("infrastructure_frame", True)])
def test_cooperative_ids_must_be_ids(root, capsys, key, value):
    info = root / "cooperative/data_info.json"
    rows = _load(info)
    rows[1][key] = value
    _dump(info, rows)
    _fails(capsys, ["inspect", root], "cooperative/data_info.json", f"[1].{key}", "expected an id string")


def test_absurd_system_error_offset_is_counted(root, capsys, caplog):
    info = root / "cooperative/data_info.json"
    rows = _load(info)
    rows[2]["system_error_offset"] = {"delta_x": 1e5, "delta_y": 0.0}
    _dump(info, rows)
    with caplog.at_level("WARNING", logger="letvic.data"):
        assert main(["inspect", str(root), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["stats"]["large_system_error_offsets"] == 1
    assert any("[2]" in r.getMessage() and "system_error_offset" in r.getMessage() for r in caplog.records)
    assert main(["inspect", str(FIXTURE), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["stats"]["large_system_error_offsets"] == 0


def test_train_bad_device_names_the_key(tmp_path, capsys):
    _fails(capsys, ["train", "--data", FIXTURE, "--out", tmp_path / "r", "--preset", "tiny", "--set", "device=gpu0"],
           "device 'gpu0'", "expected auto, cpu, cuda or cuda:N")
