"""``letvic benchmark`` through the CLI: no checkpoints -> "not available" rows, exit 0; bad flags named."""

from __future__ import annotations

import json
from pathlib import Path

from letvic.cli import main

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def test_benchmark_without_checkpoints(tmp_path, capsys):
    out = tmp_path / "bench"
    rc = main(["benchmark", "--data", str(FIXTURE), "--suite", "latency", "--latencies", "0,100", "--out", str(out),
               "--assets", str(tmp_path / "none"), "--preset", "tiny", "--no-progress"])
    assert rc == 0
    data = json.loads((out / "results.json").read_text())
    assert len(data["rows"]) == 9 * 2 and {r["status"] for r in data["rows"]} == {"not available (run with --train)"}
    assert data["latencies_ms"] == [0, 100] and data["suites"] == ["latency"]
    assert "not available (run with --train)" in (out / "results.md").read_text()
    assert "0/18 rows with metrics" in capsys.readouterr().out


def test_benchmark_bad_flags(tmp_path, capsys):
    assert main(["benchmark", "--suite", "tables", "--out", str(tmp_path)]) == 1
    assert "'tables' is not one of" in capsys.readouterr().err
    assert main(["benchmark", "--latencies", "0,abc", "--out", str(tmp_path)]) == 1
    assert main(["benchmark", "--models", "letvic_huge", "--data", str(FIXTURE), "--out", str(tmp_path)]) == 1
    assert "letvic_huge" in capsys.readouterr().err


def test_a_checkpoint_that_does_not_load_is_a_row(tmp_path):
    assets = tmp_path / "assets"
    assets.mkdir()
    (assets / "letvic_tiny.safetensors").write_bytes(b"not a safetensors file")
    out = tmp_path / "bench"
    rc = main(["benchmark", "--data", str(FIXTURE), "--suite", "latency", "--latencies", "0", "--out", str(out),
               "--assets", str(assets), "--preset", "tiny", "--models", "letvic_tiny,letvic_tiny_ab3dmot",
               "--no-progress"])
    assert rc == 0
    data = json.loads((out / "results.json").read_text())
    # LET-VIC detections + AB3DMOT runs letvic_tiny's file: it does not load either
    assert [r["status"][:39] for r in data["rows"]] == ["not available (checkpoint does not load"] * 2
    for name in ("letvic_tiny", "letvic_tiny_ab3dmot"):
        assert data["checkpoints"][name]["status"].startswith("not available (checkpoint does not load")
    assert all(c["status"].startswith("not available") for c in data["cost"]) and len(data["cost"]) == 2
