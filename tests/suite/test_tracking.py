"""The track stage reuses another model's run of the same weights instead of running them twice."""

from __future__ import annotations

import json
from pathlib import Path

from letvic.suite.cache import StageLog
from letvic.suite.config import DataKind
from letvic.suite.datasets import SuiteDataset
from letvic.suite.models import model_entries
from letvic.suite.tracking import track_stage

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def _never():
    raise AssertionError("the model was loaded: the run was not reused")


def test_the_same_weights_run_once(tmp_path):
    from letvic.engine.trainer import TrainConfig, train

    entries = {e.name: e for e in model_entries("tiny", tmp_path)}
    weights = train(FIXTURE, tmp_path / "w", TrainConfig.for_preset("tiny", [
        "clips.length=2", "num_workers=0", "max_iters=1", "val_split="]), progress=False).final_weights
    from letvic.engine.trainer import load_model

    data = SuiteDataset(DataKind.MAIN, FIXTURE, "fixture")
    log = StageLog(quiet=True)
    first = track_stage(entries["letvic_tiny"], "sha-a", lambda: load_model(weights, "cpu"), data, "val", 0,
                        tmp_path / "out", "cpu", log, progress=False)
    (first.folder / "metrics.json").write_text(json.dumps({"metrics": {"mAP": 0.5}}))
    twin = track_stage(entries["letvic_tiny_cec_global"], "sha-a", _never, data, "val", 0, tmp_path / "out", "cpu",
                       log, progress=False)
    assert twin.folder != first.folder and twin.key == first.key and twin.frames == first.frames
    assert twin.tracking.read_text() == first.tracking.read_text()
    assert (twin.folder / "metrics.json").is_file()  # its evaluation comes along (same key)
    assert log.records[-1].cached and "letvic_tiny" in log.records[-1].what
    other = track_stage(entries["letvic_tiny_cec_none"], "sha-b", lambda: load_model(weights, "cpu"), data, "val",
                        0, tmp_path / "out", "cpu", log, progress=False)
    assert not log.records[-1].cached and other.key != first.key  # other weights: a run of their own


def test_letvic_ab3dmot_runs_letvics_weights_under_its_own_key(tmp_path):
    import torch

    from letvic.baselines.letvic_detector import LETVICDetector
    from letvic.models.config import tiny
    from letvic.models.letvic import LETVIC
    from letvic.suite.cache import stage_key
    from letvic.suite.tracking import TRACK_VERSION, track_key_parts

    torch.manual_seed(0)
    model = LETVIC(tiny()).eval()
    with torch.no_grad():
        for head in model.heads.cls:  # scores spread over (0, 1): detections and births in every frame
            head.out.bias += 1.5
            head.out.weight *= 8.0
    entries = {e.name: e for e in model_entries("tiny", tmp_path)}
    data = SuiteDataset(DataKind.MAIN, FIXTURE, "fixture")
    log = StageLog(quiet=True)
    out = tmp_path / "out"
    own = track_stage(entries["letvic_tiny"], "sha-a", lambda: model, data, "val", 0, out, "cpu", log, progress=False)
    # the other kinds' keys are what they were before the diagnostic row (their caches stay valid)
    assert own.key == stage_key("track", TRACK_VERSION, checkpoint="sha-a", data="fixture", split="val",
                                latency_ms=0, device="cpu")
    assert track_key_parts(entries["letvic_tiny"]) == track_key_parts(entries["pointpillars_tiny_late"]) == {}
    diag = track_stage(entries["letvic_tiny_ab3dmot"], "sha-a", lambda: LETVICDetector(model), data, "val", 0, out,
                       "cpu", log, progress=False)
    assert diag.key != own.key and not log.records[-1].cached  # the same weights, yet not a copy of LET-VIC's run
    assert diag.folder == out / "track" / "main" / "letvic_tiny_ab3dmot" / "0ms"
    assert json.loads(diag.detection.read_text())["results"]  # boxes in it: the equality below is not trivial
    assert diag.detection.read_text() == own.detection.read_text()  # LET-VIC's detections ...
    assert diag.tracking.read_text() != own.tracking.read_text()  # ... AB3DMOT's tracks
    assert diag.frames == own.frames == 3 and diag.vehicle_only_frames == own.vehicle_only_frames == 1
    assert json.loads((diag.folder / "track.key.json").read_text())["inputs"]["tracker"] == "ab3dmot"
    again = track_stage(entries["letvic_tiny_ab3dmot"], "sha-a", _never, data, "val", 0, out, "cpu", log,
                        progress=False)
    assert again.key == diag.key and log.records[-1].cached and "(the same weights" not in log.records[-1].what
