"""The `letvic` CLI: `letvic inspect` on the bundled fixture, through letvic.cli.main."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from letvic.cli import main

FIXTURE = str(Path(__file__).resolve().parent / "fixtures/spd_mini")


def test_inspect_json(capsys):
    assert main(["inspect", FIXTURE, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sequences"] == 2 and out["pairs"] == 7 and out["missing_infrastructure"] == 1
    assert set(out["classes"]) <= {"car", "pedestrian", "bicycle", "traffic_cone"}
    assert out["classes"]["car"] > 0
    assert len(out["frames"]) == 7
    keys = {"vehicle_frame", "infrastructure_frame", "latency_s", "T_veh_from_inf", "num_vehicle_points",
            "num_infrastructure_points", "num_gt"}
    for f in out["frames"]:
        assert keys <= set(f)
    missing = [f for f in out["frames"] if f["infrastructure_frame"] is None]
    assert len(missing) == 1 and missing[0]["T_veh_from_inf"] is None and missing[0]["num_infrastructure_points"] == 0
    present = out["frames"][0]
    assert len(present["T_veh_from_inf"]) == 4 and all(len(r) == 4 for r in present["T_veh_from_inf"])
    assert present["latency_s"] == pytest.approx(0.04, abs=1e-6) and present["num_vehicle_points"] > 1000
    cal = out["calibration"]
    assert cal["median_distance_with_offset"] < cal["median_distance_without_offset"]


def test_inspect_latency_and_split(capsys):
    assert main(["inspect", FIXTURE, "--json", "--split", "train", "--latency-frames", "2",
                 "--latency-convention", "dair"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pairs"] == 4 and out["latency_convention"] == "dair"
    assert [f["infrastructure_frame"] for f in out["frames"]] == [None, None, "000500", "000501"]
    assert out["frames"][2]["latency_s"] == pytest.approx(0.24, abs=1e-6)
    # the calibration check always compares the synchronous frames, whatever the latency
    assert main(["inspect", FIXTURE, "--json", "--split", "train"]) == 0
    sync = json.loads(capsys.readouterr().out)
    assert out["calibration"] == sync["calibration"] and sync["calibration"]["matched_objects"] > 0


def test_inspect_table(capsys):
    assert main(["inspect", FIXTURE]) == 0
    text = capsys.readouterr().out
    assert "cooperative pairs       7" in text and "with system_error_offset" in text


def test_inspect_bad_root_is_a_clean_error(tmp_path, capsys):
    (tmp_path / "vehicle-side").mkdir()
    assert main(["inspect", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "data_info.json" in err and "Traceback" not in err
