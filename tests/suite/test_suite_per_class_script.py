"""benchmarks/suite_per_class.py: the per-class table of a finished suite output."""

from __future__ import annotations

import json

import pytest


def _metrics(out, model, latency, map_, car_ap05):
    """A suite metrics file with the fields the table reads."""
    per_class = {c: {"AP": 0.5, "AMOTA": 0.25} for c in ("car", "pedestrian", "bicycle")}
    per_class["traffic_cone"] = {"AP": 0.125}
    summary = {"mAP": map_, "AMOTA": 0.75, "AMOTP": 0.5, "IDS": 7.0, "per_class": per_class,
               "detection": {"per_class": {"car": {"AP_by_threshold": {"0.5": car_ap05}, "ATE": 0.375}}}}
    path = out / "track" / "main" / model / f"{latency}ms" / "metrics.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"metrics": {}, "summary": summary}))


def test_rows_in_table_order_at_the_latency_asked(tmp_path, load_script):
    script = load_script("benchmarks/suite_per_class.py")
    _metrics(tmp_path, "letv_small", 0, 0.25, 0.5)
    _metrics(tmp_path, "letvic_small", 0, 0.75, 0.625)
    _metrics(tmp_path, "letvic_small", 300, 0.5, 0.125)
    _metrics(tmp_path, "letvic_small_cec_none", 0, 0.1, 0.1)  # not a latency-suite model: left out
    lines = script.rows(tmp_path, 0)
    assert len(lines) == 4
    assert lines[2] == ("| LET-VIC | 0.750 | 0.750 | 0.500 | 7 | 0.500 / 0.250 | 0.500 / 0.250 | 0.500 / 0.250 | "
                        "0.125 | 0.625 | 0.375 |")
    assert lines[3].startswith("| LET-V | 0.250 |")
    assert script.rows(tmp_path, 300)[2].startswith("| LET-VIC | 0.500 |")
    assert script.main([str(tmp_path), "--latency", "100"]) == 1  # nothing at 100 ms


def test_a_file_that_is_not_a_suite_metrics_file_is_named(tmp_path, load_script):
    script = load_script("benchmarks/suite_per_class.py")
    path = tmp_path / "track" / "main" / "letvic_small" / "0ms" / "metrics.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"summary": {"mAP": 0.5}}))
    with pytest.raises(SystemExit, match="letvic_small/0ms/metrics.json: not a suite metrics file"):
        script.rows(tmp_path, 0)
