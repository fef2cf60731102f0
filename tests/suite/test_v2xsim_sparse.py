"""--sparse-data on a V2X-Sim 2.0 root: detected, keyed by its tables, evaluated, and trained on."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from letvic.errors import DataFormatError
from letvic.suite.cache import StageLog
from letvic.suite.config import DataKind, Suite, SuiteConfig
from letvic.suite.datasets import given_root_key, prepare_datasets
from letvic.suite.evaluation import GroundTruthCache

V2XSIM = Path(__file__).resolve().parents[2] / "tests/fixtures/v2xsim_mini"


def test_a_v2xsim_sparse_root_is_detected_and_evaluated(tmp_path):
    cfg = SuiteConfig(sparse_data=V2XSIM, out=tmp_path / "out", suites=(Suite.SPARSE,), progress=False)
    data = prepare_datasets(cfg, {DataKind.SPARSE}, StageLog())[DataKind.SPARSE]
    assert data.available and data.data_format == "V2X-Sim 2.0" and not data.simulated
    gt = GroundTruthCache().get(V2XSIM, "val")
    assert len(gt.sample_tokens) == 3 and gt.stats.boxes > 0


def test_the_key_follows_the_tables(tmp_path):
    root = tmp_path / "v2xsim"
    shutil.copytree(V2XSIM, root)
    before = given_root_key(root)
    table = root / "v2.0-mini/sample_annotation.json"
    table.write_text(table.read_text(encoding="utf-8") + "\n", encoding="utf-8")
    assert given_root_key(root) != before


def test_a_wrong_sparse_root_is_a_named_error_before_any_stage(tmp_path):
    (tmp_path / "empty").mkdir()
    cfg = SuiteConfig(sparse_data=tmp_path / "empty", out=tmp_path / "out", suites=(Suite.SPARSE,), progress=False)
    with pytest.raises(DataFormatError, match="neither a V2X-Seq-SPD root"):
        prepare_datasets(cfg, {DataKind.SPARSE}, StageLog())


def test_training_on_a_v2xsim_root(tmp_path):
    from letvic.engine.checkpoint import load_metadata
    from letvic.suite.models import model_entries
    from letvic.suite.training import resolve_checkpoint

    cfg = SuiteConfig(sparse_data=V2XSIM, out=tmp_path / "out", suites=(Suite.SPARSE,), train=True, progress=False,
                      assets=tmp_path / "no_assets", preset="tiny", budget_min=5, threads=1,
                      train_overrides=("clips.length=2", "num_workers=0", "val_split=", "max_iters=1"))
    datasets = prepare_datasets(cfg, {DataKind.SPARSE}, StageLog())
    entry = next(e for e in model_entries("tiny", tmp_path / "no_assets") if e.suite is Suite.SPARSE)
    info = resolve_checkpoint(entry, cfg, datasets, StageLog(quiet=True))
    assert info.available and info.source == "trained" and info.steps == 1
    assert load_metadata(info.path)["step"] == 1
