"""The demo's code path on the bundled fixture with a 1-step tiny model (not the shipped models)."""

from pathlib import Path

import pytest
from PIL import Image

from letvic.engine.demo import DemoConfig, run_demo
from letvic.engine.trainer import TrainConfig, train
from letvic.errors import ConfigError

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


@pytest.fixture(scope="module")
def tiny_checkpoints(tmp_path_factory):
    base = tmp_path_factory.mktemp("ckpt")
    fast = ["clips.length=2", "num_workers=0", "val_split=", "max_iters=1"]
    vic = train(FIXTURE, base / "vic", TrainConfig.for_preset("tiny", fast), progress=False).final_weights
    v = train(FIXTURE, base / "v", TrainConfig.for_preset("tiny", fast + ["model.use_infrastructure=false"]),
              progress=False).final_weights
    return {"LET-VIC": vic, "LET-V": v}


def test_demo_runs_evaluates_and_draws(tmp_path, tiny_checkpoints):
    report = run_demo(DemoConfig(out=tmp_path / "demo", data=FIXTURE, split="val", models=tiny_checkpoints,
                                 draw_frames=2), progress=False)
    assert set(report.metrics) == {"LET-VIC", "LET-V"}
    for m in report.metrics.values():
        assert 0.0 <= m["mAP"] <= 1.0 and m["AMOTA"] is not None
    assert report.metrics["LET-V"]["vehicle_only_frames"] == 3  # the whole val sequence
    assert report.metrics["LET-VIC"]["vehicle_only_frames"] == 1  # the fixture's missing infrastructure frame
    assert len(report.pngs) == 2 and report.gif is not None
    with Image.open(report.gif) as gif:
        assert gif.n_frames == 2 and gif.size[0] > 2 * gif.size[1] * 0.9  # two panels side by side
    assert "LET-VIC" in report.table() and (tmp_path / "demo" / "metrics.json").is_file()
    assert (tmp_path / "demo" / "letvic_tracking.json").is_file()


def test_missing_checkpoint_named(tmp_path):
    with pytest.raises(ConfigError, match="nope.safetensors"):
        run_demo(DemoConfig(out=tmp_path, data=FIXTURE, models={"LET-VIC": tmp_path / "nope.safetensors"}),
                 progress=False)


def test_tracking_results_respect_the_box_limit(tiny_checkpoints):
    from dataclasses import replace

    import numpy as np

    from letvic.data.spd_reader import SPDDataset
    from letvic.engine.inference import track_dataset
    from letvic.engine.trainer import load_model
    from letvic.models.letvic import LETVIC

    trained = load_model(tiny_checkpoints["LET-VIC"])
    everything = replace(trained.cfg.tracking, birth_score=0.0, miss_score=0.0, report_score=0.0)
    model = LETVIC(replace(trained.cfg, tracking=everything))  # every query becomes a reported track
    model.load_state_dict(trained.state_dict())
    ds = SPDDataset(FIXTURE, split="val")
    run = track_dataset(model, ds, progress=False, max_tracks=3)
    assert run.capped_frames == len(ds) == len(run.tracking)
    for pred in run.tracking:
        assert len(pred.boxes) == 3
    uncapped = track_dataset(model, ds, progress=False)
    best = np.sort(uncapped.tracking[0].score)[::-1][:3]
    np.testing.assert_allclose(np.sort(run.tracking[0].score)[::-1], best)
