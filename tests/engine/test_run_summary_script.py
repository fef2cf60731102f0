"""benchmarks/run_summary.py: the line docs/training.md's tables come from, and its errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from letvic.engine.trainer import TrainConfig, train
from letvic.errors import LetvicError

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "fixtures" / "spd_mini"


def test_summary_of_a_run_and_errors_that_name_the_file(tmp_path, capsys, load_script):
    rs = load_script("benchmarks/run_summary.py")
    train(FIXTURE, tmp_path / "run", TrainConfig.for_preset("tiny", [
        "clips.length=2", "num_workers=0", "max_iters=2", "log_every=1", "val_split=val"]), progress=False)
    line = rs.summary(tmp_path / "run", logs=1)
    assert line.startswith("run: steps 2, 0 min, loss ") and "clips/s " in line and "val mAP " in line

    with pytest.raises(LetvicError, match="nope/log.jsonl: not found"):
        rs.summary(tmp_path / "nope", logs=10)
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "log.jsonl").write_text('{"kind": "val", "mAP": 0.1}\n{"kind": "tra')  # no train record, truncated
    with pytest.raises(LetvicError, match="empty/log.jsonl: no train records"):
        rs.summary(empty, logs=10)
    unfinished = tmp_path / "unfinished"
    unfinished.mkdir()
    (unfinished / "log.jsonl").write_text('{"kind": "train", "loss": 3.0, "step": 1}\n')
    with pytest.raises(LetvicError, match="final.safetensors"):
        rs.summary(unfinished, logs=10)
    assert rs.main([str(tmp_path / "run"), str(tmp_path / "nope")]) == 1
    out = capsys.readouterr()
    assert out.out.startswith("run: steps 2") and "nope/log.jsonl" in out.err
