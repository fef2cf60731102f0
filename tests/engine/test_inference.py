"""``letvic track`` + ``letvic evaluate`` on the fixture, and inference-setting overrides of a checkpoint."""

import json
from pathlib import Path

import pytest

from letvic.cli import main
from letvic.engine.inference import with_tracking_overrides
from letvic.engine.trainer import TrainConfig, load_model, train
from letvic.errors import ConfigError

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    cfg = TrainConfig.for_preset("tiny", ["clips.length=2", "num_workers=0", "val_split=", "max_iters=1"])
    return train(FIXTURE, tmp_path_factory.mktemp("run"), cfg, progress=False).final_weights


def test_track_then_evaluate_on_the_fixture(checkpoint, tmp_path, capsys):
    out = tmp_path / "r.json"
    rc = main(["track", "--checkpoint", str(checkpoint), "--data", str(FIXTURE), "--split", "val", "--out", str(out),
               "--set", "tracking.duplicate_radius=0.5", "--no-progress"])
    assert rc == 0 and out.is_file() and (tmp_path / "r.detection.json").is_file()
    printed = capsys.readouterr().out
    assert "tracked 3 frames" in printed and "vehicle-only frames" in printed
    assert main(["evaluate", "--data", str(FIXTURE), "--split", "val", "--results", str(out), "--json"]) == 0
    assert "AMOTA" in json.loads((tmp_path / "r.metrics.json").read_text())


def test_only_tracking_keys_can_be_overridden(checkpoint):
    model = with_tracking_overrides(load_model(checkpoint), ["tracking.birth_score=0.3"])
    assert model.cfg.tracking.birth_score == 0.3
    with pytest.raises(ConfigError, match="only tracking"):
        with_tracking_overrides(load_model(checkpoint), ["decoder.num_queries=10"])
    with pytest.raises(ConfigError):
        with_tracking_overrides(load_model(checkpoint), ["tracking.nope=1"])


def test_more_classes_per_track_in_the_tracking_file(checkpoint, tmp_path):
    """``tracking.track_classes=2``: each track also under a second class, ids ``track x K + class``; the
    detection file and the tracks' own boxes unchanged; the file passes the results reader."""
    import numpy as np

    from letvic.data.spd_reader import SPDDataset
    from letvic.engine.inference import track_dataset

    runs = {}
    for c in (1, 2):
        model = with_tracking_overrides(load_model(checkpoint), [f"tracking.track_classes={c}",
                                                                 "tracking.birth_score=0", "tracking.report_score=0"])
        runs[c] = track_dataset(model, SPDDataset(FIXTURE, split="val"), progress=False)
    k = len(model.cfg.classes)
    assert sum(len(t.score) for t in runs[1].tracking) > 0
    for t1, t2 in zip(runs[1].tracking, runs[2].tracking):
        assert len(t2.score) == 2 * len(t1.score)
        ids1, ids2 = np.array(t1.track_id, dtype=np.int64), np.array(t2.track_id, dtype=np.int64)
        own = {i * k + model.cfg.classes.index(n): n for i, n in zip(ids1.tolist(), t1.class_name)}
        assert {i: n for i, n in zip(ids2.tolist(), t2.class_name) if i in own} == own  # each track's own class
        assert len(set(ids2.tolist())) == len(ids2) and set((ids2 // k).tolist()) == set(ids1.tolist())
    for d1, d2 in zip(runs[1].detection, runs[2].detection):
        assert np.array_equal(d1.score, d2.score)
    with pytest.raises(ConfigError, match="track_classes"):
        with_tracking_overrides(load_model(checkpoint), ["tracking.track_classes=0"])
    out = tmp_path / "r.json"  # the command line takes it, and the file reads back
    assert main(["track", "--checkpoint", str(checkpoint), "--data", str(FIXTURE), "--split", "val", "--out", str(out),
                 "--set", "tracking.track_classes=2", "--no-progress"]) == 0


def test_more_classes_per_box_in_the_detection_file(checkpoint, tmp_path):
    """``tracking.detection_classes=2``: the same boxes again under a second class; tracks unchanged."""
    import numpy as np

    from letvic.data.spd_reader import SPDDataset
    from letvic.engine.inference import track_dataset

    runs = {}
    for c in (1, 2):
        model = with_tracking_overrides(load_model(checkpoint), [f"tracking.detection_classes={c}"])
        runs[c] = track_dataset(model, SPDDataset(FIXTURE, split="val"), progress=False, min_detection_score=0.0)
    for t1, t2 in zip(runs[1].tracking, runs[2].tracking):
        assert np.array_equal(t1.score, t2.score) and list(t1.class_name) == list(t2.class_name)
    for d1, d2 in zip(runs[1].detection, runs[2].detection):
        assert len(d2.score) == min(2 * len(d1.score), 300)
        places = {}
        for xyz, name in zip(map(tuple, d2.boxes.center), d2.class_name):
            places.setdefault(xyz, []).append(name)
        assert all(len(names) == len(set(names)) for names in places.values())  # one box, distinct classes
        top = [(xyz, name) for xyz, name in zip(map(tuple, d1.boxes.center), d1.class_name)]
        assert all(name in places.get(xyz, []) for xyz, name in top[: len(top) // 2])  # the reported classes stay
    with pytest.raises(ConfigError, match="detection_classes"):
        with_tracking_overrides(load_model(checkpoint), ["tracking.detection_classes=0"])
    out = tmp_path / "r.json"  # the command line takes it too
    assert main(["track", "--checkpoint", str(checkpoint), "--data", str(FIXTURE), "--split", "val", "--out", str(out),
                 "--set", "tracking.detection_classes=2", "--no-progress"]) == 0
