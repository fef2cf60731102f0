"""Checkpoint resolution: shipped, finished run, resumed run, not available."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from letvic.engine.trainer import train
from letvic.suite.cache import StageLog
from letvic.suite.config import DataKind, SuiteConfig
from letvic.suite.datasets import SuiteDataset, given_root_key
from letvic.suite.models import model_entries
from letvic.suite.training import NOT_AVAILABLE, checkpoint_metadata, resolve_checkpoint

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"
TWO_STEPS = ("clips.length=2", "num_workers=0", "val_split=", "max_iters=2")


def test_resume_shipped_and_not_available(tmp_path):
    entry = next(e for e in model_entries("tiny", tmp_path / "assets") if e.name == "letvic_tiny")
    datasets = {DataKind.MAIN: SuiteDataset(DataKind.MAIN, FIXTURE, given_root_key(FIXTURE))}
    cfg = SuiteConfig(out=tmp_path / "out", preset="tiny", train=False, train_overrides=TWO_STEPS,
                      assets=tmp_path / "assets", budget_min=5, threads=1, progress=False)
    run_dir = cfg.out / "train" / entry.name
    # an interrupted run: step 1 of 2, a 'last' checkpoint but no 'final'
    train(FIXTURE, run_dir, entry.train_config(TWO_STEPS, 300.0, 1), progress=False, stop_after=1)
    assert (run_dir / "last.safetensors").is_file() and not (run_dir / "final.safetensors").exists()
    assert resolve_checkpoint(entry, cfg, datasets, StageLog(quiet=True)).status == NOT_AVAILABLE

    log = StageLog(quiet=True)
    info = resolve_checkpoint(entry, replace(cfg, train=True), datasets, log)
    assert info.available and info.source == "trained" and info.steps == 2  # resumed, not restarted
    assert info.path == run_dir / "final.safetensors" and info.budget_s == 300.0 and info.hardware.startswith("CPU")
    assert info.train_s is not None and info.train_s > 0
    assert "resumed" in log.records[-1].what and not log.records[-1].cached

    again = StageLog(quiet=True)
    assert resolve_checkpoint(entry, cfg, datasets, again).sha256 == info.sha256 and again.records[0].cached

    entry.checkpoint.parent.mkdir(parents=True)
    shutil.copy(info.path, entry.checkpoint)  # a shipped checkpoint wins over the run folder
    shipped = resolve_checkpoint(entry, cfg, datasets, StageLog(quiet=True))
    assert shipped.source == "shipped" and shipped.path == entry.checkpoint and shipped.steps == 2


def test_a_two_stage_checkpoint_counts_both_stages(tmp_path):
    from letvic.engine.trainer import TrainConfig

    entry = next(e for e in model_entries("tiny", tmp_path / "assets") if e.name == "letvic_tiny")
    first = train(FIXTURE, tmp_path / "s1", TrainConfig.for_preset("tiny", list(TWO_STEPS)), progress=False)
    second = train(FIXTURE, tmp_path / "s2", TrainConfig.for_preset("tiny", list(TWO_STEPS[:3]) + [
        "max_iters=1", f"init_from={first.final_weights}"]), progress=False)
    entry.checkpoint.parent.mkdir(parents=True)
    shutil.copy(second.final_weights, entry.checkpoint)
    cfg = SuiteConfig(out=tmp_path / "out", preset="tiny", assets=tmp_path / "assets", progress=False)
    datasets = {DataKind.MAIN: SuiteDataset(DataKind.MAIN, FIXTURE, given_root_key(FIXTURE))}
    info = resolve_checkpoint(entry, cfg, datasets, StageLog(quiet=True))
    assert info.source == "shipped" and info.steps == 2 + 1  # stage 2's step and stage 1's two
    own = [checkpoint_metadata(p)["training"]["seconds"] for p in (first.final_weights, second.final_weights)]
    assert info.train_s == pytest.approx(sum(own), abs=0.11)  # both stages' training time


def test_letvic_ab3dmot_uses_letvics_checkpoint_and_trains_no_copy(tmp_path):
    entries = {e.name: e for e in model_entries("tiny", tmp_path / "assets")}
    diag, vic = entries["letvic_tiny_ab3dmot"], entries["letvic_tiny"]
    datasets = {DataKind.MAIN: SuiteDataset(DataKind.MAIN, FIXTURE, given_root_key(FIXTURE))}
    cfg = SuiteConfig(out=tmp_path / "out", preset="tiny", train=True, train_overrides=TWO_STEPS[:3] + ("max_iters=1",),
                      assets=tmp_path / "assets", budget_min=5, threads=1, progress=False)
    log = StageLog(quiet=True)
    first = resolve_checkpoint(diag, cfg, datasets, log)  # asks first: trains letvic_tiny's run, not its own
    assert first.available and first.path == cfg.out / "train" / "letvic_tiny" / "final.safetensors"
    assert [(r.what, r.cached) for r in log.records] == [("letvic_tiny (1 steps)", False)]
    own = resolve_checkpoint(vic, cfg, datasets, log)
    assert (own.path, own.sha256) == (first.path, first.sha256) and log.records[-1].cached
    again = resolve_checkpoint(diag, cfg, datasets, log)
    assert again.sha256 == first.sha256 and log.records[-1].what == "letvic_tiny (for letvic_tiny_ab3dmot)"
    assert sorted(p.name for p in (cfg.out / "train").iterdir()) == ["letvic_tiny"]  # one training run

    vic.checkpoint.parent.mkdir(parents=True)
    shutil.copy(first.path, vic.checkpoint)  # shipped: letvic_tiny's file is the diagnostic row's too
    shipped = resolve_checkpoint(diag, replace(cfg, train=False), datasets, StageLog(quiet=True))
    assert shipped.source == "shipped" and shipped.path == vic.checkpoint and shipped.sha256 == first.sha256
