"""The whole suite on tiny simulated scenes with 1-step tiny models: every stage, every output, then
a re-run that is entirely cached, and a changed latency that re-runs only what it changes."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
from PIL import Image

from letvic.suite.cache import StageLog
from letvic.suite.config import DataKind, Suite, SuiteConfig
from letvic.suite.runner import run_benchmark
from letvic.suite.training import NOT_AVAILABLE

from .conftest import tiny_suite_kwargs

STAGES = {"simulate", "check", "train", "track", "evaluate", "cost", "visual"}


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    cfg = SuiteConfig(**tiny_suite_kwargs(tmp_path_factory.mktemp("suite") / "out"))
    return cfg, run_benchmark(cfg, StageLog(quiet=True))


def test_all_suites_write_every_output(first_run):
    cfg, report = first_run
    # latency: 9 models (with LET-VIC detections + AB3DMOT, FFNet, V2VNet), cec: 4 modes x (error, no error),
    # sparse: 2 models; each at 2 latencies
    by_suite = {s.value: [r for r in report.rows if r.suite == s.value] for s in Suite}
    assert len(by_suite["latency"]) == 9 * 2 and len(by_suite["cec"]) == 4 * 2 * 2 and len(by_suite["sparse"]) == 2 * 2
    assert all(r.ok for r in report.rows), [(r.model, r.status) for r in report.rows if not r.ok]
    for r in report.rows:
        assert 0.0 <= r.mAP <= 1.0 and r.AMOTA is not None and r.mAP_car is not None and r.frames > 0
        assert r.steps == 1 and r.checkpoint_sha256
    assert {r.dataset for r in by_suite["cec"]} == {"main", "clean"}
    assert {r.latency_ms for r in report.rows} == {0, 100}
    letv = next(r for r in by_suite["latency"] if r.display == "LET-V" and r.latency_ms == 0)
    assert letv.vehicle_only_frames == letv.frames  # LET-V never uses the infrastructure
    letv_100 = next(r for r in by_suite["latency"] if r.display == "LET-V" and r.latency_ms == 100)
    assert letv_100.mAP == letv.mAP and letv_100.AMOTA == letv.AMOTA  # tracked once, repeated per latency
    assert [r.what for r in report.log.records if r.stage == "track" and r.what.startswith("letv_tiny ")] \
        == ["letv_tiny on main @ 0 ms"]

    data = json.loads(report.results_json.read_text())
    assert len(data["rows"]) == len(report.rows) and data["hardware"].startswith(("CPU", "GPU"))
    assert data["datasets"]["clean"]["status"] == "ok"  # the GT identity check passed
    assert set(data["checkpoints"]) == {r.model for r in report.rows}
    assert all(c["status"] == "ok" and c["steps"] == 1 for c in data["checkpoints"].values())
    md = report.results_md.read_text()
    for title in ("Table I", "Table II", "Table III", "Cost per frame", "Checkpoints", "Visual comparison"):
        assert title in md
    assert "PointPillars (late) + AB3DMOT" in md and "LET-VIC (CEC per_query)" in md and "recovered mAP" in md
    assert "| LET-VIC detections + AB3DMOT | 0 |" in md.split("## Table I")[1].split("## Table III")[0]

    assert set(report.plots) == {"latency", "cec", "sparse"}
    for png in report.plots.values():
        assert png.is_file() and png.stat().st_size > 10_000 and f"]({png.relative_to(cfg.out)})" in md
    assert len(report.visual) == 2 and all(p.is_file() for p in report.visual)
    with Image.open(report.gif) as gif:
        assert gif.n_frames == 2 and gif.size[0] > 6 * gif.size[1]  # GT + 9 latency-suite models side by side

    costs = {c.model: c for c in report.costs}
    assert len(costs) == len(data["checkpoints"])
    vic, v = costs["letvic_tiny"], costs["letv_tiny"]
    assert vic.parameters > 0 and vic.macs > v.macs > 0
    assert vic.sent_bytes_fp32 == 2 * vic.sent_bytes_fp16 > 0 and v.sent_bytes_fp32 == 0
    assert vic.raw_points_bytes > 0 and vic.ms_per_frame > 0
    # measured in a fresh process: the model and its activations, not 0 after earlier stages' peaks
    assert all(c.peak_memory_mb is not None and c.peak_memory_mb > 1.0 for c in costs.values()), \
        {c.model: c.peak_memory_mb for c in costs.values()}
    early, mid = costs["pointpillars_tiny_early"], costs["pointpillars_tiny_intermediate"]
    assert early.sent_bytes_fp32 == pytest.approx(early.raw_points_bytes, rel=0.5)  # early fusion sends the points
    assert mid.sent_bytes_fp32 > 0 and costs["pointpillars_tiny_vehicle"].sent_bytes_fp32 == 0
    assert costs["pointpillars_tiny_late"].sent_bytes_fp32 >= 0
    for name in ("ffnet_tiny", "v2vnet_tiny"):  # the serialised message: fp16 about half the fp32 bytes
        c = costs[name]
        assert c.parameters > 0 and c.macs > 0 and c.ms_per_frame > 0 and c.what_is_sent.endswith("serialised")
        assert 0.4 * c.sent_bytes_fp32 < c.sent_bytes_fp16 < 0.6 * c.sent_bytes_fp32
    assert "FFNet + AB3DMOT" in md and "V2VNet + AB3DMOT" in md
    diag = costs["letvic_tiny_ab3dmot"]  # LET-VIC's model, and what it is sent; its time adds AB3DMOT's
    assert (diag.parameters, diag.macs, diag.sent_bytes_fp32, diag.what_is_sent) == \
        (vic.parameters, vic.macs, vic.sent_bytes_fp32, vic.what_is_sent) and diag.ms_per_frame > 0

    ran = {r.stage for r in report.log.records if not r.cached}
    assert ran == STAGES


def test_letvic_ab3dmot_row_runs_letvics_checkpoint_through_ab3dmot(first_run):
    cfg, report = first_run
    assert report.checkpoints["letvic_tiny_ab3dmot"].sha256 == report.checkpoints["letvic_tiny"].sha256
    trained = [r.what for r in report.log.records if r.stage == "train" and not r.cached]
    assert not any("ab3dmot" in w for w in trained) and not (cfg.out / "train" / "letvic_tiny_ab3dmot").exists()
    for ms in cfg.latencies_ms:
        own, diag = (cfg.out / "track" / "main" / name / f"{ms}ms" for name in ("letvic_tiny", "letvic_tiny_ab3dmot"))
        assert (diag / "detection.json").read_text() == (own / "detection.json").read_text()  # its detections
        key, own_key = (json.loads((d / "track.key.json").read_text()) for d in (diag, own))
        assert key["inputs"]["tracker"] == "ab3dmot" and key["key"] != own_key["key"]
    rows = {(r.model, r.latency_ms): r for r in report.rows if r.suite == "latency"}
    for ms in cfg.latencies_ms:
        diag = rows[("letvic_tiny_ab3dmot", ms)]
        assert diag.display == "LET-VIC detections + AB3DMOT" and diag.mAP == rows[("letvic_tiny", ms)].mAP
        assert diag.vehicle_only_frames < diag.frames  # LET-VIC reads the infrastructure: tracked at every latency


def test_rerun_is_cached_and_a_new_latency_redoes_only_its_stages(first_run):
    cfg, _ = first_run
    again = run_benchmark(cfg, StageLog(quiet=True))
    assert again.log.records and not again.log.ran_stages(), [r.line() for r in again.log.ran_stages()]
    assert {r.stage for r in again.log.records} == STAGES
    assert [r.to_json() for r in again.rows] == [r.to_json() for r in first_run[1].rows]

    one = replace(cfg, suites=(Suite.LATENCY,), models=("letvic_tiny",), latencies_ms=(0, 100, 200))
    changed = run_benchmark(one, StageLog(quiet=True))
    ran = [(r.stage, r.what) for r in changed.log.ran_stages() if r.stage != "visual"]  # fewer panels: redrawn
    assert sorted(s for s, _ in ran) == ["evaluate", "track"] and all("200 ms" in w for _, w in ran)
    assert len(changed.rows) == 3 and all(r.ok for r in changed.rows)


def test_a_foreign_metrics_file_is_re_evaluated_not_a_crash(first_run):
    cfg, report = first_run
    one = replace(cfg, suites=(Suite.LATENCY,), models=("letvic_tiny",), latencies_ms=(0,))
    metrics = next(cfg.out.glob("track/main/letvic_tiny/0ms/metrics.json"))
    metrics.write_text(json.dumps({"protocol": "x", "mAP": 0.0}))  # e.g. `letvic evaluate --out` wrote it
    again = run_benchmark(one, StageLog(quiet=True))
    assert [(r.stage, r.what) for r in again.log.ran_stages() if r.stage != "visual"] \
        == [("evaluate", "letvic_tiny on main @ 0 ms")]
    before = next(r for r in report.rows if r.suite == "latency" and r.model == "letvic_tiny" and r.latency_ms == 0)
    assert again.rows[0].mAP == before.mAP and "metrics" in json.loads(metrics.read_text())


def test_missing_checkpoint_without_train_is_a_row_not_a_crash(first_run, tmp_path):
    cfg, report = first_run
    main_root = report.datasets[DataKind.MAIN.value].root
    bare = SuiteConfig(data=main_root, out=tmp_path / "bare", suites=(Suite.LATENCY,), latencies_ms=(0,),
                       train=False, preset="tiny", assets=tmp_path / "empty", progress=False,
                       models=("letvic_tiny", "pointpillars_tiny_late"))
    out = run_benchmark(bare, StageLog(quiet=True))
    assert [r.status for r in out.rows] == [NOT_AVAILABLE, NOT_AVAILABLE]
    assert all(c.status == NOT_AVAILABLE for c in out.costs) and not out.plots and not out.visual
    assert NOT_AVAILABLE in out.results_md.read_text()
