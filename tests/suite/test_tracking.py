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
