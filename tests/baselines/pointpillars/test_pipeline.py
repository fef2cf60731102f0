"""End to end on the fixture: letvic train --model pointpillars (CLI, 2 steps), letvic baseline, letvic evaluate;
load_detector and detect_and_track directly."""

import json
from pathlib import Path

import pytest
import torch

from letvic.baselines.ab3dmot.tracker import AB3DMOTConfig, TrackingFrame
from letvic.baselines.pipeline import detect_and_track, load_detector
from letvic.baselines.pointpillars import FusionMode, PointPillars, preset
from letvic.cli import main
from letvic.data.objects import Detections
from letvic.data.spd_reader import SPDDataset
from letvic.engine.checkpoint import load_weights, save_weights
from letvic.errors import DataFormatError
from letvic.geometry.boxes import Boxes3D

FIXTURE = Path(__file__).resolve().parents[2] / "fixtures" / "spd_mini"
FAST = ["num_workers=0", "val_split=", "log_every=1", "checkpoint_every=1", "clips.latency_frames=0,1"]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("pp") / "run"
    rc = main(["train", "--model", "pointpillars", "--fusion", "early", "--preset", "tiny", "--data", str(FIXTURE),
               "--out", str(out), "--no-progress", *sum((["--set", s] for s in FAST + ["max_iters=2"]), [])])
    assert rc == 0
    return out / "final.safetensors"


def test_cli_training_writes_a_pointpillars_checkpoint(checkpoint, capsys):
    _, meta = load_weights(checkpoint)
    assert meta["architecture"] == "pointpillars" and meta["step"] == 2 and meta["preset"] == "tiny"
    assert meta["pointpillars"]["fusion"] == "early" and "model" not in meta
    model = load_detector(checkpoint)
    assert isinstance(model, PointPillars) and model.cfg.fusion is FusionMode.EARLY and not model.training


def test_baseline_then_evaluate(checkpoint, tmp_path, capsys):
    out = tmp_path / "results" / "pp.json"
    rc = main(["baseline", "--detector", str(checkpoint), "--data", str(FIXTURE), "--split", "val",
               "--latency-frames", "1", "--tracking-frame", "world", "--out", str(out), "--no-progress"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "3 frames of 1 sequences" in printed and "vehicle-only frames" in printed
    detection = out.with_name("pp.detection.json")
    assert out.is_file() and detection.is_file()
    tracking = json.loads(out.read_text())
    assert set(tracking["results"]) == {"000010", "000011", "000012"}
    for results in (out, detection):
        rc = main(["evaluate", "--data", str(FIXTURE), "--split", "val", "--results", str(results), "--json",
                   "--workers", "1"])
        assert rc == 0
        summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert 0.0 <= summary["mAP"] <= 1.0


def test_detect_and_track_counts_and_resets_per_sequence(checkpoint):
    model = load_detector(checkpoint)
    ds = SPDDataset(FIXTURE, split=None)
    run = detect_and_track(model, ds, AB3DMOTConfig(min_score=0.0), progress=False)
    assert run.frames == len(ds) == len(run.tracking) == len(run.detection)
    assert run.vehicle_only_frames == 1  # frame 000011 has no infrastructure sweep
    assert run.seconds > 0 and [p.frame_id for p in run.detection] == list(ds.frame_ids)
    for p in run.detection:
        assert p.boxes.frame == "vehicle_lidar" and all(t == "" for t in p.track_id)
    # world-frame tracking reports world boxes
    world = detect_and_track(model, ds, AB3DMOTConfig(tracking_frame=TrackingFrame.WORLD), progress=False)
    assert all(p.boxes.frame in ("world",) or len(p.boxes) == 0 for p in world.tracking)


def test_tracks_restart_per_sequence():
    # a detector that always sees the same car: each sequence's ids start at 1
    model = PointPillars(preset("tiny"))
    car = Detections(Boxes3D([[10.0, 0.0, -1.0]], [[4.5, 1.9, 1.6]], [0.0]), ["car"], [0.9])
    model.detect = lambda frame: car
    run = detect_and_track(model, SPDDataset(FIXTURE, split=None), progress=False)
    ids = [p.track_id.tolist() for p in run.tracking]
    assert ids[:4] == [[], [], ["1"], ["1"]] and ids[4:] == [[], [], ["1"]]


def test_load_detector_rejects_other_checkpoints(tmp_path):
    path = tmp_path / "letvic.safetensors"
    save_weights(path, {"w": torch.zeros(1)}, {"model": {}, "preset": "tiny", "step": 0})
    with pytest.raises(DataFormatError, match="not a PointPillars checkpoint"):
        load_detector(path)
    with pytest.raises(DataFormatError, match="not found"):
        load_detector(tmp_path / "missing.safetensors")
    bad = tmp_path / "bad.safetensors"
    save_weights(bad, {"w": torch.zeros(1)}, {"architecture": "pointpillars", "pointpillars": {"fusion": "sideways"}})
    with pytest.raises(DataFormatError, match="invalid PointPillars configuration"):
        load_detector(bad)


def test_low_scores_are_detected_but_not_tracked_by_default():
    model = PointPillars(preset("tiny"))
    weak = Detections(Boxes3D([[10.0, 0.0, -1.0]], [[4.5, 1.9, 1.6]], [0.0]), ["car"], [0.05])
    model.detect = lambda frame: weak
    ds = SPDDataset(FIXTURE, split="train")
    run = detect_and_track(model, ds, progress=False)
    assert all(len(p.boxes) == 0 for p in run.tracking) and all(len(p.boxes) == 1 for p in run.detection)
    run = detect_and_track(model, ds, AB3DMOTConfig(min_score=0.0), progress=False)
    assert [len(p.boxes) for p in run.tracking] == [0, 0, 1, 1]


def test_cli_rejects_fusion_for_letvic_and_unknown_presets(tmp_path, capsys):
    assert main(["train", "--fusion", "early", "--preset", "tiny", "--data", str(FIXTURE),
                 "--out", str(tmp_path / "x")]) == 1
    assert "--fusion applies to --model pointpillars only" in capsys.readouterr().err
    assert main(["train", "--model", "pointpillars", "--preset", "paper", "--data", str(FIXTURE),
                 "--out", str(tmp_path / "y")]) == 1
    assert "unknown PointPillars preset 'paper'" in capsys.readouterr().err
