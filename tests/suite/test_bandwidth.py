"""The bandwidth table: settings tracked with their measured message sizes, cached, a missing codec checkpoint
reported, the fusion baselines taken from the run's rows, the table, plot and results.json list."""

import json
from pathlib import Path

import torch

from letvic.engine.checkpoint import save_weights
from letvic.models.config import preset
from letvic.models.letvic import LETVIC
from letvic.overrides import to_dict
from letvic.suite.bandwidth import BandwidthSetting, bandwidth_markdown, run_bandwidth, write_bandwidth
from letvic.suite.cache import StageLog
from letvic.suite.rows import CostRow, ResultRow

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def test_bandwidth_records_table_and_plot(tmp_path):
    torch.manual_seed(0)
    model = LETVIC(preset("tiny"))
    assets = tmp_path / "assets"
    save_weights(assets / "base.safetensors", model.state_dict(), {"model": to_dict(model.cfg)})
    settings = [BandwidthSetting("none", "base.safetensors"), BandwidthSetting("int8", "base.safetensors"),
                BandwidthSetting("k8", "missing.safetensors")]
    rows = [ResultRow(suite="latency", model="pointpillars_small_late", display="late", dataset="main",
                      latency_ms=ms, mAP=0.3, AMOTA=0.2) for ms in (0, 300)]
    costs = [CostRow("pointpillars_small_late", "late", sent_bytes_fp32=1400.0)]
    (tmp_path / "results.json").write_text(json.dumps({"rows": []}))
    log = StageLog()
    records = run_bandwidth(FIXTURE, "val", assets, tmp_path, "cpu", log, rows, costs, progress=False,
                            settings=settings)
    by = {(r.codec, r.latency_ms): r for r in records}
    none, int8 = by[("none", 0)], by[("int8", 0)]
    assert none.status == "ok" and int8.status == "ok" and none.frames > 0
    assert int8.bytes_per_frame < none.bytes_per_frame / 3  # int8 + zstd against float32
    assert by[("k8", 300)].status.startswith("not available")
    assert by[("late fusion (boxes)", 300)].bytes_per_frame == 1400.0
    assert by[("early fusion (points)", 0)].status.startswith("not in this run")
    md, png = write_bandwidth(records, tmp_path)
    assert png is not None and png.stat().st_size > 0 and "| int8 |" in md.read_text()
    saved = json.loads((tmp_path / "results.json").read_text())["bandwidth"]
    assert {"codec", "bytes_per_frame", "latency_ms", "mAP", "AMOTA"} <= set(saved[0])
    ran = len(log.ran_stages())
    again = run_bandwidth(FIXTURE, "val", assets, tmp_path, "cpu", log, rows, costs, progress=False,
                          settings=settings)
    assert len(log.ran_stages()) == ran  # every stage cached the second time
    assert bandwidth_markdown(again) == bandwidth_markdown(records)
