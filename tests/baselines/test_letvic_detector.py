"""LET-VIC detections + AB3DMOT on the fixture: the adapter's detections are LET-VIC's own detection
file (state carried through each sequence, reset between them), AB3DMOT tracks them, and
``letvic baseline`` takes a LET-VIC checkpoint."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from letvic.baselines.ab3dmot.tracker import AB3DMOTConfig
from letvic.baselines.letvic_detector import LETVICDetector
from letvic.baselines.pipeline import FrameDetector, detect_and_track, load_frame_detector
from letvic.baselines.pointpillars import PointPillars
from letvic.cli import main
from letvic.data.spd_reader import SPDDataset
from letvic.engine.checkpoint import save_weights
from letvic.engine.inference import track_dataset
from letvic.eval.results import read_results, results_from_predictions, write_results
from letvic.models.config import tiny
from letvic.models.letvic import LETVIC
from letvic.overrides import to_dict

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def _confident_tiny() -> LETVIC:
    """A tiny untrained LET-VIC whose class scores spread over (0, 1) (an untrained head scores every
    query at the focal prior, 0.01: no detections, no births), with de-duplication on, so that the
    score threshold, the life cycle's births and misses and the duplicate radius all act."""
    torch.manual_seed(0)
    cfg = tiny()
    cfg = dataclasses.replace(cfg, tracking=dataclasses.replace(cfg.tracking, duplicate_radius=6.0))
    model = LETVIC(cfg)
    with torch.no_grad():
        for head in model.heads.cls:
            head.out.bias += 1.5
            head.out.weight *= 8.0
    return model.eval()


def _detection_file(run, path: Path) -> str:
    return write_results(path, results_from_predictions(run.detection, "detection")).read_text()


@pytest.fixture(scope="module")
def runs():
    """LET-VIC's own run and LET-VIC detections + AB3DMOT, over both fixture sequences (4 + 3 frames)."""
    model = _confident_tiny()
    ds = SPDDataset(FIXTURE, split=None)
    own = track_dataset(model, ds, progress=False)
    tbd = detect_and_track(LETVICDetector(model), ds, AB3DMOTConfig(min_score=0.0), progress=False)
    return model, ds, own, tbd


def test_detections_are_letvics_own_detection_file(runs, tmp_path):
    model, ds, own, tbd = runs
    assert sum(len(p.boxes) for p in own.detection) > 100  # not trivially equal: boxes in every frame
    assert len(own.detection[0].boxes) < model.cfg.decoder.num_queries  # the duplicate radius removed some
    assert _detection_file(tbd, tmp_path / "tbd.json") == _detection_file(own, tmp_path / "own.json")
    assert tbd.frames == own.frames == len(ds) and tbd.vehicle_only_frames == own.vehicle_only_frames == 1


def test_the_equality_depends_on_the_state_carried_through_the_sequence(runs, tmp_path):
    """A detector that restarts LET-VIC every frame (no track queries) gives another detection file, so
    the equality above checks that the adapter runs the model as ``track_dataset`` does."""
    model, ds, own, _ = runs

    class Restarting(LETVICDetector):
        def detect(self, frame):
            self.reset()
            return super().detect(frame)

    restarted = detect_and_track(Restarting(model), ds, progress=False)
    first = restarted.detection[0]
    assert np.array_equal(first.score, own.detection[0].score)  # frame 1 of a sequence: nothing to carry
    assert _detection_file(restarted, tmp_path / "r.json") != _detection_file(own, tmp_path / "own.json")


def test_ab3dmot_tracks_them_into_a_tracking_file(runs, tmp_path):
    model, ds, own, tbd = runs
    cars = [int((p.class_name == "car").sum()) for p in tbd.tracking]
    # AB3DMOT's min_hits = 3 for cars: none before a sequence's third frame (sequences of 4 and 3 frames)
    assert cars[:2] == [0, 0] and cars[4:6] == [0, 0] and sum(cars) > 0, cars
    path = write_results(tmp_path / "tracking.json", results_from_predictions(tbd.tracking, "tracking"))
    back = read_results(path, "tracking")
    assert back.num_boxes == sum(len(s) for s in results_from_predictions(tbd.tracking, "tracking").samples.values())
    assert back.num_boxes > 0
    # AB3DMOT's tracks, not LET-VIC's: another association of the same detections
    own_ids = [p.track_id.tolist() for p in own.tracking]
    assert [p.track_id.tolist() for p in tbd.tracking] != own_ids


def test_both_detectors_satisfy_the_protocol_and_say_when_they_run_vehicle_only():
    from letvic.baselines.pointpillars import FusionMode, preset

    ds = SPDDataset(FIXTURE, split="val")
    with_inf, without = ds[0], ds[1]
    assert with_inf.infrastructure is not None and without.infrastructure is None
    vic = LETVICDetector(LETVIC(tiny()))
    letv = LETVICDetector(LETVIC(dataclasses.replace(tiny(), use_infrastructure=False)))
    early, vehicle = PointPillars(preset("tiny", FusionMode.EARLY)), PointPillars(preset("tiny", FusionMode.VEHICLE))
    for det in (vic, letv, early, vehicle):
        assert isinstance(det, FrameDetector)
        det.reset()
        assert det.vehicle_only(without)
    assert [d.vehicle_only(with_inf) for d in (vic, letv, early, vehicle)] == [False, True, False, True]


def _letvic_checkpoint(model: LETVIC, path: Path) -> Path:
    save_weights(path, model.state_dict(), {"model": to_dict(model.cfg), "preset": "tiny", "step": 0})
    return path


def test_letvic_baseline_cli_takes_a_letvic_checkpoint(tmp_path, capsys):
    ckpt = _letvic_checkpoint(_confident_tiny(), tmp_path / "letvic_tiny.safetensors")
    loaded = load_frame_detector(ckpt)
    assert isinstance(loaded, LETVICDetector) and not loaded.training
    common = ["--data", str(FIXTURE), "--split", "val", "--latency-frames", "1", "--no-progress"]
    assert main(["track", "--checkpoint", str(ckpt), "--out", str(tmp_path / "own.json"), *common]) == 0
    assert main(["baseline", "--detector", str(ckpt), "--out", str(tmp_path / "tbd.json"), *common]) == 0
    printed = capsys.readouterr().out
    assert "LET-VIC detections + AB3DMOT (vehicle frame): 3 frames of 1 sequences" in printed
    own = (tmp_path / "own.detection.json").read_text()
    assert json.loads(own)["results"] and (tmp_path / "tbd.detection.json").read_text() == own
    assert set(json.loads((tmp_path / "tbd.json").read_text())["results"]) == {"000010", "000011", "000012"}
