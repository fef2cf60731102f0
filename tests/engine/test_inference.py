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
    assert "AMOTA" in json.loads((tmp_path / "metrics.json").read_text())


def test_only_tracking_keys_can_be_overridden(checkpoint):
    model = with_tracking_overrides(load_model(checkpoint), ["tracking.birth_score=0.3"])
    assert model.cfg.tracking.birth_score == 0.3
    with pytest.raises(ConfigError, match="only tracking"):
        with_tracking_overrides(load_model(checkpoint), ["decoder.num_queries=10"])
    with pytest.raises(ConfigError):
        with_tracking_overrides(load_model(checkpoint), ["tracking.nope=1"])
