"""``letvic record`` end to end on the SPD fixture, ``--record`` of track / baseline / demo, and bad input: one
line naming the flag or file, exit 1 (2 for a malformed flag value), no traceback."""

import json

import pytest

from letvic.cli import main
from letvic.engine.demo import SHIPPED
from letvic.eval.protocol import SPD_NUSCENES_V1


def _fails(capsys, argv, *names, code=1):
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == code, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if "error" in line]
    assert len(lines) == 1, err
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


@pytest.mark.parametrize("suffix", [".rrd", ".mcap"])
def test_record_both_formats(tmp_path, spd_root, results_file, capsys, suffix, read_rrd, read_mcap):
    out = tmp_path / "rec" / f"run{suffix}"
    assert main(["record", "--data", str(spd_root), "--results", str(results_file), "--split", "all", "--out", str(out),
                 "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "recorded 7 frames of 2 sequence(s)" in text and "vehicle-only frames (no infrastructure sweep): 1" in text
    if suffix == ".rrd":
        assert len(read_rrd(out)["/world/ego/tracks"]) == 7
    else:
        assert len(read_mcap(out)[1]["/tracks/boxes"]) == 7


def test_record_a_frame_range_of_a_split(tmp_path, spd_root, results_file, capsys, read_mcap):
    out = tmp_path / "val.mcap"
    # the results file holds every frame: with --split val, its train tokens are unknown to the split
    _fails(capsys, ["record", "--data", spd_root, "--results", results_file, "--split", "val", "--out", out],
           results_file, "unknown sample token")
    val = tmp_path / "val.json"
    payload = json.loads(results_file.read_text())
    payload["results"] = {k: v for k, v in payload["results"].items() if k.startswith("00001")}
    val.write_text(json.dumps(payload))
    assert main(["record", "--data", str(spd_root), "--results", str(val), "--frames", "1:", "--out", str(out),
                 "--no-progress"]) == 0
    assert "recorded 2 frames of 1 sequence(s)" in capsys.readouterr().out
    frames = [m["frame_id"] for _, m in read_mcap(out)[1]["/letvic/frame"]]
    assert frames == ["000011", "000012"]


def test_bad_output_paths(tmp_path, spd_root, results_file, capsys):
    base = ["record", "--data", spd_root, "--results", results_file, "--split", "all", "--out"]
    _fails(capsys, base + [tmp_path / "run.txt"], "--out", "unknown recording format '.txt'")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    _fails(capsys, base + [blocker / "run.rrd"], "--out", "is a file, not a folder")
    _fails(capsys, ["record", "--data", spd_root, "--results", results_file.with_suffix(".rrd"), "--out",
                    results_file.with_suffix(".rrd")], "--out", "also an input")


def test_missing_empty_and_unrelated_results(tmp_path, spd_root, capsys):
    base = ["record", "--data", spd_root, "--split", "all", "--out", tmp_path / "run.mcap", "--results"]
    _fails(capsys, base + [tmp_path / "missing.json"], "missing.json", "cannot read the results file")
    empty = tmp_path / "empty.json"
    empty.write_text("")
    _fails(capsys, base + [empty], "empty.json", "not valid JSON")
    empty.write_text(json.dumps({"meta": {}, "results": {}}))
    _fails(capsys, base + [empty], "empty.json", "'results'", "holds no sample")
    no_boxes = tmp_path / "no_boxes.json"
    no_boxes.write_text(json.dumps({"results": {"000000": []}}))
    _fails(capsys, ["record", "--data", spd_root, "--split", "all", "--frames", "4:6", "--out", tmp_path / "r.mcap",
                    "--results", no_boxes], "--results", "none of the 2 frames")
    assert not (tmp_path / "run.mcap").exists() and not (tmp_path / "r.mcap").exists()


def test_bad_frames_flag(tmp_path, spd_root, results_file, capsys):
    base = ["record", "--data", spd_root, "--results", results_file, "--split", "all", "--out", tmp_path / "r.rrd"]
    for bad in ("5", "a:b", "3:1", "-1:2"):
        with pytest.raises(SystemExit) as exc:
            main([str(a) for a in base + ["--frames", bad]])
        err = capsys.readouterr().err
        assert exc.value.code == 2 and "--frames" in err and "Traceback" not in err
    _fails(capsys, base + ["--frames", "7:"], "--frames 7:", "has 7 frames")


def test_track_record(tmp_path, spd_root, capsys, read_mcap):
    """``--record`` beside the results files (the shipped LET-VIC on the fixture's 3 val frames)."""
    out = tmp_path / "track" / "res.json"
    rec = tmp_path / "track" / "run.mcap"
    assert main([str(a) for a in ["track", "--checkpoint", SHIPPED["LET-VIC"], "--data", spd_root, "--split", "val",
                                  "--out", out, "--record", rec, "--device", "cpu", "--no-progress"]]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out} and " in text and f"wrote {rec} (3 frames)" in text
    topics, messages = read_mcap(rec)
    tracked = json.loads(out.read_text())["results"]
    # the recording shows every reported box; the tracking results file holds the tracking classes only (a
    # traffic cone, or a track's cone hypothesis with track_classes > 1, is left out of it)
    tracking_classes = set(SPD_NUSCENES_V1.classes("tracking"))
    shown = [[e for e in m["entities"] if {d["key"]: d["value"] for d in e["metadata"]}["class"] in tracking_classes]
             for _, m in messages["/tracks/boxes"]]
    assert [len(e) for e in shown] == [len(tracked[f]) for f in ("000010", "000011", "000012")]
    ids = [{d["key"]: d["value"] for d in e["metadata"]}["track_id"] for e in shown[0]]
    assert sorted(ids) == sorted(b["tracking_id"] for b in tracked["000010"])


def test_baseline_record(tmp_path, spd_root, capsys, read_rrd):
    """LET-VIC's own detections + AB3DMOT, recorded in Rerun format."""
    rec = tmp_path / "baseline" / "run.rrd"
    assert main([str(a) for a in ["baseline", "--detector", SHIPPED["LET-VIC"], "--data", spd_root, "--split", "val",
                                  "--out", tmp_path / "baseline" / "res.json", "--record", rec, "--device", "cpu",
                                  "--no-progress"]]) == 0
    assert f"wrote {rec} (3 frames)" in capsys.readouterr().out
    assert len(read_rrd(rec)["/world/ego/tracks"]) == 3


def test_record_flag_is_checked_before_any_work(tmp_path, spd_root, capsys):
    _fails(capsys, ["track", "--checkpoint", SHIPPED["LET-VIC"], "--data", spd_root, "--out", tmp_path / "r.json",
                    "--record", tmp_path / "run.gif"], "--record", "unknown recording format")
    _fails(capsys, ["track", "--checkpoint", SHIPPED["LET-VIC"], "--data", spd_root, "--out", tmp_path / "r.mcap",
                    "--record", tmp_path / "r.mcap"], "--record", "also an input")
    _fails(capsys, ["baseline", "--detector", SHIPPED["LET-VIC"], "--data", spd_root, "--out", tmp_path / "r.json",
                    "--record", tmp_path / "run"], "--record", "no suffix")
    _fails(capsys, ["demo", "--out", tmp_path / "demo", "--record", tmp_path / "run.png"], "--record",
           "unknown recording format")
    assert not (tmp_path / "demo" / "data").exists()  # nothing simulated
    assert not (tmp_path / "r.json").exists()
