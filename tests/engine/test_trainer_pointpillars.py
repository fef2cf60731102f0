"""The training engine with the PointPillars architecture: config, checkpoint metadata, validation, resume."""

from pathlib import Path

import pytest
import torch

from letvic.baselines.pipeline import load_detector
from letvic.baselines.pointpillars import FusionMode, PointPillars
from letvic.engine.run_log import read_log
from letvic.engine.trainer import Architecture, TrainConfig, load_model, train
from letvic.errors import ConfigError
from letvic.overrides import from_dict, to_dict

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"
FAST = ["num_workers=0", "log_every=1", "checkpoint_every=1", "clips.latency_frames=0,1"]


def test_config_for_pointpillars():
    cfg = TrainConfig.for_pointpillars("tiny", "intermediate", ["pointpillars.nms_iou=0.2"])
    assert cfg.architecture is Architecture.POINTPILLARS and cfg.pointpillars.fusion is FusionMode.INTERMEDIATE
    assert cfg.clips.length == 1 and cfg.optim.backbone_lr_mult == 1.0 and cfg.pointpillars.nms_iou == 0.2
    assert from_dict(TrainConfig, to_dict(cfg)) == cfg
    assert TrainConfig.for_preset("tiny").architecture is Architecture.LETVIC
    with pytest.raises(ConfigError):
        TrainConfig.for_pointpillars("paper", "early")


def test_train_validates_with_ab3dmot_and_checkpoints_the_config(tmp_path):
    cfg = TrainConfig.for_pointpillars("tiny", "late", FAST + ["max_iters=2", "val_split=val"])
    result = train(FIXTURE, tmp_path / "run", cfg, progress=False)
    assert result.steps == 2 and isinstance(result.model, PointPillars)
    assert set(result.val_metrics) >= {"mAP", "AMOTA", "AMOTP", "MOTA", "IDS", "ms_per_frame"}
    records = read_log(tmp_path / "run" / "log.jsonl")
    train_recs = [r for r in records if r["kind"] == "train"]
    assert [r["step"] for r in train_recs] == [1, 2] and "loss_dir" in train_recs[0]
    assert any(r["kind"] == "val" for r in records)
    reloaded = load_detector(result.final_weights)
    assert reloaded.cfg == cfg.pointpillars
    a, b = result.model.state_dict(), reloaded.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(ConfigError, match="letvic baseline"):  # letvic track on a detector checkpoint
        load_model(result.final_weights)


def test_resume_continues_identically(tmp_path):
    cfg = TrainConfig.for_pointpillars("tiny", "early", FAST + ["max_iters=3", "val_split="])
    full = train(FIXTURE, tmp_path / "full", cfg, progress=False)
    part = train(FIXTURE, tmp_path / "part", cfg, progress=False, stop_after=1)
    resumed = train(FIXTURE, tmp_path / "part", cfg, resume=True, progress=False)
    assert part.steps == 1 and resumed.steps == 3
    assert resumed.losses == pytest.approx(full.losses, rel=1e-6, abs=1e-6)
