"""The CEC upper bound's data: the same scenes without calibration error must have the same GT."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from letvic.data.spd_reader import SPDDataset
from letvic.suite.cache import StageLog
from letvic.suite.config import DataKind
from letvic.suite.config import Suite, SuiteConfig
from letvic.suite.datasets import (checked_same_ground_truth, prepare_datasets, recorded_sim_config, same_ground_truth,
                                   simulated_dataset)

from .conftest import tiny_sim

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def test_zero_error_copy_has_the_same_gt_and_a_different_calibration(tmp_path):
    sim = tiny_sim("benchmark", 0.3)
    log = StageLog(quiet=True)
    main = simulated_dataset(DataKind.MAIN, tmp_path / "main", sim, log, progress=False)
    clean = simulated_dataset(DataKind.CLEAN, tmp_path / "clean", sim.replace(calib_error_m=0.0, calib_error_deg=0.0),
                              log, progress=False)
    other = simulated_dataset(DataKind.MAIN, tmp_path / "other", sim.replace(seed=5), log, progress=False)
    assert main.key != clean.key
    assert same_ground_truth(main.root, clean.root, "val") == (True, "")
    a, b = SPDDataset(main.root, split="val")[0], SPDDataset(clean.root, split="val")[0]
    assert not np.allclose(a.T_veh_from_inf, b.T_veh_from_inf, atol=1e-3)  # only the calibration differs
    assert np.array_equal(a.infrastructure.points, b.infrastructure.points)
    identical, why = same_ground_truth(main.root, other.root, "val")
    assert not identical and why

    assert checked_same_ground_truth(main, clean, "val", tmp_path, log) == (True, "")
    cached = StageLog(quiet=True)
    assert checked_same_ground_truth(main, clean, "val", tmp_path, cached) == (True, "")
    assert cached.records[0].cached
    # re-simulating the same config is cached; another config replaces the folder
    assert simulated_dataset(DataKind.MAIN, tmp_path / "main", sim, cached, progress=False).key == main.key
    assert cached.records[-1].cached


def test_given_simulated_data_gets_its_error_free_copy(tmp_path):
    sim = tiny_sim("benchmark", 0.3)
    main = simulated_dataset(DataKind.MAIN, tmp_path / "given", sim, StageLog(quiet=True), progress=False)
    assert recorded_sim_config(main.root) == sim
    assert recorded_sim_config(FIXTURE) is None  # not written by the simulator
    cfg = SuiteConfig(data=main.root, out=tmp_path / "out", suites=(Suite.CEC,), progress=False)
    datasets = prepare_datasets(cfg, {DataKind.MAIN, DataKind.CLEAN}, StageLog(quiet=True))
    clean = datasets[DataKind.CLEAN]
    assert clean.available and clean.simulated and clean.root == tmp_path / "out" / "data" / "data_noerror"
    assert recorded_sim_config(clean.root) == sim.replace(calib_error_m=0.0, calib_error_deg=0.0)
    real = prepare_datasets(SuiteConfig(data=FIXTURE, out=tmp_path / "out2", progress=False),
                            {DataKind.MAIN, DataKind.CLEAN}, StageLog(quiet=True))
    assert not real[DataKind.CLEAN].available and "--clean-data" in real[DataKind.CLEAN].reason


def test_given_data_whose_scenes_the_simulator_no_longer_writes_is_refused_with_a_hint(tmp_path):
    sim = tiny_sim("benchmark", 0.3)
    main = simulated_dataset(DataKind.MAIN, tmp_path / "given", sim, StageLog(quiet=True), progress=False)
    frame = SPDDataset(main.root, split="val").frame_ids[0]
    label = main.root / "cooperative" / "label" / f"{frame}.json"
    boxes = json.loads(label.read_text())
    label.write_text(json.dumps(boxes[1:]))  # as if another simulator version had written the scenes
    cfg = SuiteConfig(data=main.root, out=tmp_path / "out", suites=(Suite.CEC,), progress=False)
    clean = prepare_datasets(cfg, {DataKind.MAIN, DataKind.CLEAN}, StageLog(quiet=True))[DataKind.CLEAN]
    assert not clean.available
    assert f"frame {frame}: {len(boxes) - 1} vs {len(boxes)} GT boxes" in clean.reason
    assert "older simulator" in clean.reason and "--clean-data" in clean.reason


def test_a_cached_gt_check_is_recomputed_when_invalid(tmp_path):
    """issue 18: gt_check.json holding anything but {identical: bool, why: str} is not trusted."""
    from letvic.suite.datasets import SuiteDataset

    fixture = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"
    main = SuiteDataset(DataKind.MAIN, fixture, "a")
    clean = SuiteDataset(DataKind.CLEAN, fixture, "b")
    log = StageLog(quiet=True)
    assert checked_same_ground_truth(main, clean, "val", tmp_path, log) == (True, "")
    assert checked_same_ground_truth(main, clean, "val", tmp_path, log) == (True, "") and log.records[-1].cached
    for text in ('{"identical": "yes", "why": ""}', '{"why": ""}', "[true]", "{"):
        (tmp_path / "gt_check.json").write_text(text)
        assert checked_same_ground_truth(main, clean, "val", tmp_path, log) == (True, "")
        assert not log.records[-1].cached
    assert len(log.invalid) == 4 and {e.stage for e in log.invalid} == {"check"}
