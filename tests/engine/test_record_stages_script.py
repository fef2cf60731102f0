"""benchmarks/record_stages.py: adds the first stage to a second stage's checkpoint, errors name the file."""

from __future__ import annotations

import torch

from letvic.engine.checkpoint import load_weights, save_weights, trained_totals


def test_record_stages_script(tmp_path, capsys, load_script):
    for name, step, seconds in (("s1", 1667, 2503.9), ("s2", 1515, 2440.8)):
        save_weights(tmp_path / name / "final.safetensors", {"w": torch.ones(2)},
                     {"step": step, "training": {"seconds": seconds, "init_from": ""}})
    out = tmp_path / "shipped.safetensors"
    rs = load_script("benchmarks/record_stages.py")
    assert rs.main([str(tmp_path / "s2" / "final.safetensors"), str(tmp_path / "s1" / "final.safetensors"),
                    "--out", str(out)]) == 0
    assert "3182 steps, 82 min over both stages" in capsys.readouterr().out
    assert trained_totals(load_weights(out)[1]) == (3182, 4944.7)
    assert rs.main([str(out), str(tmp_path / "missing.safetensors")]) == 1
    assert "missing.safetensors" in capsys.readouterr().err
