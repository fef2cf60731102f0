"""The scripts behind docs/training.md's recipe and throughput tables, on the fixture with a tiny model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from letvic.engine.checkpoint import save_weights
from letvic.models.config import tiny
from letvic.models.letvic import LETVIC
from letvic.overrides import to_dict

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "fixtures" / "spd_mini"


def _checkpoint(path: Path) -> Path:
    model = LETVIC(tiny())
    save_weights(path, model.state_dict(), {"model": to_dict(model.cfg)})
    return path


def test_profile_train_prints_every_phase(capsys, load_script):
    script = load_script("benchmarks/profile_train.py")
    script.main(["--data", str(FIXTURE), "--preset", "tiny", "--steps", "2", "--warmup", "1", "--profile-steps", "1",
                 "--clip-length", "2", "--json", "--set", "num_workers=0", "--top", "1000"])
    out = capsys.readouterr().out
    result = json.loads(out[: out.index("\n}") + 2])
    phases = result["ms_per_step"]
    assert {"data loading", "vehicle_pillars", "trunk", "encoder", "decoder", "backward", "optimiser step",
            "assignment + loss"} <= set(phases)
    assert all(v >= 0 for v in phases.values()) and result["frames_per_s"] > 0
    assert "grid_sampler" in out  # the operator table follows (every operator: a top-15 cut depends on timing)


def test_eval_checkpoints_and_tune_lifecycle(tmp_path, capsys, load_script):
    ckpt = _checkpoint(tmp_path / "m.safetensors")
    ev = load_script("benchmarks/eval_checkpoints.py")
    assert ev.main([str(ckpt), "--data", str(FIXTURE), "--json"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(line) >= {"mAP", "AMOTA", "car", "AP", "ms_per_frame"} and "0.5" in line["car"]["AP_by_threshold"]
    assert ev.main([str(tmp_path / "missing.safetensors"), "--data", str(FIXTURE)]) == 1
    assert "missing.safetensors" in capsys.readouterr().err

    tune = load_script("benchmarks/tune_lifecycle.py")
    assert tune.main([str(ckpt), "--data", str(FIXTURE), "--birth", "0.3,0.5", "--write",
                      str(tmp_path / "tuned.safetensors")]) == 0
    out = capsys.readouterr().out
    assert out.count("\n| 0.") == 2 and (tmp_path / "tuned.safetensors").is_file()


def _run_folder(path: Path, length: int, records: list[dict]) -> Path:
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({"clips": {"length": length}}))
    (path / "log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def test_val_curve_counts_frames_across_stages(tmp_path, capsys, load_script):
    script = load_script("benchmarks/plot_val_curve.py")
    val = lambda step, m: {"step": step, "kind": "val", "mAP": m, "AMOTA": 0.1, "car_AP_0.5": 0.2}  # noqa: E731
    det = _run_folder(tmp_path / "det", 1, [{"step": 50, "kind": "train"}, val(50, 0.3), val(100, 0.4)])
    trk = _run_folder(tmp_path / "trk", 3, [val(20, 0.5), {"step": 30, "kind": "train"}])
    points = script.curve([det, trk])
    assert [(q["stage"], q["frames"]) for q in points] == [("det", 50), ("det", 100), ("trk", 160)]
    out = tmp_path / "curve.png"
    assert script.main([f"M={det},{trk}", "--out", str(out)]) == 0
    assert out.stat().st_size > 0 and "trk step 20 (160 frames): mAP 0.500" in capsys.readouterr().out
    assert script.main([f"M={tmp_path / 'missing'}", "--out", str(out)]) == 1
    assert script.main(["no-label", "--out", str(out)]) == 1


def test_identity_switches_counts_add_up(tmp_path, capsys, load_script):
    torch.manual_seed(0)
    ckpt = _checkpoint(tmp_path / "m.safetensors")
    script = load_script("benchmarks/identity_switches.py")
    every = ["--set", "tracking.birth_score=0", "--set", "tracking.report_score=0", "--set", "tracking.miss_score=0"]
    assert script.main([str(ckpt), "--data", str(FIXTURE), "--split", "train", "--match-m", "1000", "--json",
                        *every]) == 0
    table = json.loads(capsys.readouterr().out)
    assert table and sum(r["gt"] for r in table.values()) > 0
    for row in table.values():
        assert row["matched"] + row["missed"] == row["gt"]
        assert row["by_track"] + row["by_birth"] == row["matched"]
        assert row["old_reported"] + row["old_unreported"] + row["old_dead"] == row["switches"]
        assert 0 <= row["side_changed"] <= row["switches"]
    # every query reported and a 1 km radius: every object with a reported query of its class is matched
    assert sum(r["matched"] for r in table.values()) > 0
    assert script.main([str(ckpt), "--data", str(FIXTURE), "--match-m", "0"]) == 1
    assert "--match-m" in capsys.readouterr().err


def test_profile_inference_times_every_module(tmp_path, capsys, load_script):
    ckpt = _checkpoint(tmp_path / "m.safetensors")
    script = load_script("benchmarks/profile_inference.py")
    assert script.main([str(ckpt), "--data", str(FIXTURE), "--split", "train", "--frames", "3", "--warmup", "1",
                        "--json"]) == 0
    ms = json.loads(capsys.readouterr().out)
    assert {"step", "prepare", "vehicle_pillars", "trunk", "encoder", "decoder"} <= set(ms)
    assert all(v >= 0 for v in ms.values()) and ms["step"] >= ms["encoder"] + ms["decoder"]
    assert script.main([str(ckpt), "--data", str(FIXTURE), "--frames", "1", "--warmup", "1"]) == 1
    assert "--warmup" in capsys.readouterr().err


def test_velocity_errors_measures_a_results_file_against_the_gt(tmp_path, capsys, load_script):
    from letvic.eval.ground_truth import ground_truth_from_spd
    from letvic.eval.results import SampleBoxes, Results, ResultKind, ResultsMeta, write_results

    gt = ground_truth_from_spd(FIXTURE, "train")
    script = load_script("benchmarks/velocity_errors.py")

    def results(velocity_of):  # every GT box reported where it is, with a chosen velocity
        samples = {}
        for token, f in gt.frames.items():
            b = f.boxes
            v = np.stack([velocity_of(x) for x in np.nan_to_num(b.velocity)]) if len(b) else np.zeros((0, 2))
            boxes = type(b)(b.center, b.size, b.yaw, v, b.frame)
            samples[token] = SampleBoxes(token, boxes, f.class_name, np.ones(len(b)), np.array([""] * len(b), object))
        path = tmp_path / f"r{len(list(tmp_path.iterdir()))}.json"
        write_results(path, Results(ResultKind.DETECTION, samples, ResultsMeta()))
        return str(path)

    exact, zero = results(lambda v: v), results(lambda v: np.zeros(2))
    assert script.main([exact, zero, "--data", str(FIXTURE), "--split", "train", "--json"]) == 0
    a, b = (json.loads(line) for line in capsys.readouterr().out.splitlines())
    assert a["matches"] > 0 and a["matches"] == b["matches"]
    assert a["error"] < 1e-3 and a["speed_ratio_median"] == pytest.approx(1.0, abs=1e-3)
    assert b["error"] == pytest.approx(b["error_zero"], abs=1e-3) and b["error_zero"] > 0
    assert script.main([exact, "--data", str(FIXTURE), "--match-m", "nan"]) == 1
    assert "--match-m" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("{")
    assert script.main([str(tmp_path / "bad.json"), "--data", str(FIXTURE)]) == 1
    assert "bad.json" in capsys.readouterr().err
