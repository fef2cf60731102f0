"""Suite configuration parsing and the model list."""

from __future__ import annotations

from pathlib import Path

import pytest

from letvic.errors import ConfigError
from letvic.suite.config import ASSETS, DataKind, ModelKind, Suite, SuiteConfig, parse_latencies
from letvic.suite.models import model_entries, select_entries


def test_parse_suites_and_latencies():
    assert Suite.parse_list("all") == (Suite.LATENCY, Suite.CEC, Suite.SPARSE)
    assert Suite.parse_list("cec, sparse") == (Suite.CEC, Suite.SPARSE)
    with pytest.raises(ConfigError, match="'tables' is not one of"):
        Suite.parse_list("tables")
    assert parse_latencies("0,100, 200,300") == (0, 100, 200, 300)
    assert parse_latencies("100,100,0") == (100, 0)
    with pytest.raises(ConfigError, match="'1e2x' is not an integer"):
        parse_latencies("0,1e2x")
    with pytest.raises(ConfigError, match="negative"):
        parse_latencies("-100")
    with pytest.raises(ConfigError, match="latencies_ms"):
        SuiteConfig(latencies_ms=())


def test_clean_sim_keeps_the_scenes_and_drops_the_error():
    cfg = SuiteConfig()
    clean = cfg.clean_sim
    assert clean.calib_error_m == 0.0 and clean.calib_error_deg == 0.0
    assert clean.replace(calib_error_m=cfg.benchmark_sim.calib_error_m,
                         calib_error_deg=cfg.benchmark_sim.calib_error_deg) == cfg.benchmark_sim


def test_model_entries_match_the_checkpoint_names():
    entries = model_entries()
    names = [e.name for e in entries]
    assert names[:9] == ["letvic_small", "letv_small", "pointpillars_small_vehicle", "pointpillars_small_early",
                         "pointpillars_small_intermediate", "pointpillars_small_late", "letvic_small_ab3dmot",
                         "ffnet_small", "v2vnet_small"]
    assert names[9:13] == [f"letvic_small_cec_{m}" for m in ("none", "global", "per_query", "predicted")]
    assert all(e.checkpoint == ASSETS / f"{e.train_name}.safetensors" for e in entries)
    assert all(e.train_name == e.name for e in entries if e.name != "letvic_small_ab3dmot")
    assert {e.kind for e in entries[2:6]} == {ModelKind.POINTPILLARS}
    assert [e.kind for e in entries[7:9]] == [ModelKind.FFNET, ModelKind.V2VNET]
    assert all(e.kind.tracked_by_ab3dmot and e.suite is Suite.LATENCY for e in entries[7:9])
    sparse = [e for e in entries if e.suite is Suite.SPARSE]
    assert [e.display for e in sparse] == ["LET-V", "LET-VIC"] and all(e.train_data is DataKind.SPARSE for e in sparse)
    assert model_entries("tiny", Path("/x"))[0].checkpoint == Path("/x/letvic_tiny.safetensors")


def test_letvic_ab3dmot_runs_letvics_checkpoint():
    by_name = {e.name: e for e in model_entries("tiny", Path("/x"))}
    diag, vic = by_name["letvic_tiny_ab3dmot"], by_name["letvic_tiny"]
    assert diag.display == "LET-VIC detections + AB3DMOT" and diag.suite is Suite.LATENCY
    assert diag.kind is ModelKind.LETVIC_AB3DMOT and diag.kind.tracked_by_ab3dmot
    assert ModelKind.POINTPILLARS.tracked_by_ab3dmot and not ModelKind.LETVIC.tracked_by_ab3dmot
    assert diag.checkpoint == vic.checkpoint == Path("/x/letvic_tiny.safetensors")  # no file of its own
    assert diag.train_name == "letvic_tiny" and diag.train_config() == vic.train_config()


def test_train_configs_of_the_entries():
    from letvic.engine.trainer import Architecture
    from letvic.models.config import CECMode

    by_name = {e.name: e for e in model_entries("tiny")}
    cec = by_name["letvic_tiny_cec_predicted"].train_config(("max_iters=3",), time_budget_s=60.0, threads=1)
    assert cec.model.encoder.cec is CECMode.PREDICTED and cec.max_iters == 3 and cec.time_budget_s == 60.0
    assert cec.threads == 1 and cec.preset == "tiny"
    assert by_name["letv_tiny"].train_config().model.use_infrastructure is False
    pp = by_name["pointpillars_tiny_late"].train_config()
    assert pp.architecture is Architecture.POINTPILLARS and pp.pointpillars.fusion.value == "late"
    ff, vv = by_name["ffnet_tiny"].train_config(), by_name["v2vnet_tiny"].train_config()
    assert ff.architecture is Architecture.FFNET and ff.ffnet.stage.value == "fusion" and ff.clips.length == 1
    assert vv.architecture is Architecture.V2VNET and vv.v2vnet.rounds == 2
    with pytest.raises(ConfigError, match="unknown key"):
        by_name["letvic_tiny"].train_config(("model.nope=1",))


def test_select_entries():
    entries = model_entries()
    assert {e.suite for e in select_entries(entries, (Suite.CEC,))} == {Suite.CEC}
    chosen = select_entries(entries, (Suite.LATENCY, Suite.SPARSE), ("LET-V",))
    assert [e.name for e in chosen] == ["letv_small", "letv_small_sparse"]  # a display name matches both
    assert [e.name for e in select_entries(entries, (Suite.LATENCY,), ("letvic_small",))] == ["letvic_small"]
    with pytest.raises(ConfigError, match="unknown \\['letvic_huge'\\]"):
        select_entries(entries, (Suite.LATENCY,), ("letvic_huge",))
