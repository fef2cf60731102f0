"""The evaluate stage re-computes a cached metrics.json it cannot trust (issue 18), counted in StageLog.invalid."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from letvic.suite.cache import StageLog
from letvic.suite.evaluation import GroundTruthCache, evaluate_stage, parse_metrics
from letvic.suite.rows import METRICS
from letvic.suite.tracking import TrackOutput

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


@pytest.fixture
def track(tmp_path) -> TrackOutput:
    """An empty tracked run (no boxes) over the fixture's val split."""
    from letvic.data.formats import open_dataset
    from letvic.eval.results import FramePredictions, results_from_predictions, write_results
    from letvic.geometry.boxes import Boxes3D

    import numpy as np

    ds = open_dataset(FIXTURE, split="val")
    empty = Boxes3D(np.zeros((0, 3)), np.ones((0, 3)), np.zeros(0), np.zeros((0, 2)), "vehicle_lidar")
    preds = [FramePredictions(fid, empty, np.array([], dtype=object), np.zeros(0),
                              ds.get(i, load_points=False).vehicle.T_world_from_lidar, track_id=np.array([], dtype=object))
             for i, fid in enumerate(ds.frame_ids)]
    folder = tmp_path / "run"
    folder.mkdir()
    write_results(folder / "tracking.json", results_from_predictions(preds, "tracking"))
    write_results(folder / "detection.json", results_from_predictions(preds, "detection"))
    return TrackOutput(folder, "k" * 64, folder / "tracking.json", folder / "detection.json", len(preds), 0, 1.0)


def test_parse_metrics_bounds():
    ok = {"mAP": 0.5, "mAP_car": None, "AMOTA": 0.0, "AMOTA_car": 1.0, "AMOTP": 2.0, "AMOTP_car": 1.2, "MOTA": -3.0,
          "IDS": 4}
    assert parse_metrics({"metrics": ok}) == ok
    assert parse_metrics({"metrics": {"mAP": 0.5}}) == {k: (0.5 if k == "mAP" else None) for k in METRICS}
    for key, value in (("mAP", 1.5), ("AMOTA", -0.1), ("AMOTP", 7.0), ("MOTA", 1.2), ("IDS", -1), ("IDS", 2.5),
                       ("mAP", "0.5"), ("mAP", True)):
        with pytest.raises(ValueError, match=key):
            parse_metrics({"metrics": ok | {key: value}})


@pytest.mark.parametrize("edit", [
    lambda m: m["metrics"].update(mAP=7.0),  # a score above 1: a hand edit
    lambda m: m["metrics"].update(IDS="many"),
    lambda m: m.update(metrics=[1, 2]),
    lambda m: m.pop("metrics"),  # e.g. overwritten by letvic evaluate --out
])
def test_an_invalid_cached_metrics_file_is_recomputed(track, edit):
    gts, log = GroundTruthCache(), StageLog(quiet=True)
    first = evaluate_stage(track, FIXTURE, "val", gts, log, "run")
    assert not log.records[-1].cached and first["mAP"] == 0.0
    assert evaluate_stage(track, FIXTURE, "val", gts, log, "run") == first and log.records[-1].cached
    path = track.folder / "metrics.json"
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    again = evaluate_stage(track, FIXTURE, "val", gts, log, "run")
    assert again == first and not log.records[-1].cached
    assert len(log.invalid) == 1 and log.invalid[0].path == path and log.invalid[0].stage == "evaluate"
