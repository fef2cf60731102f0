"""The track stage reuses another model's run of the same weights instead of running them twice."""

from __future__ import annotations

import json

import pytest
from pathlib import Path

from letvic.suite.cache import StageLog
from letvic.suite.config import DataKind
from letvic.suite.datasets import SuiteDataset
from letvic.suite.models import model_entries
from letvic.suite.tracking import track_stage

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def _never():
    raise AssertionError("the model was loaded: the run was not reused")


def test_the_same_weights_run_once(tmp_path):
    from letvic.engine.trainer import TrainConfig, train

    entries = {e.name: e for e in model_entries("tiny", tmp_path)}
    weights = train(FIXTURE, tmp_path / "w", TrainConfig.for_preset("tiny", [
        "clips.length=2", "num_workers=0", "max_iters=1", "val_split="]), progress=False).final_weights
    from letvic.engine.trainer import load_model

    data = SuiteDataset(DataKind.MAIN, FIXTURE, "fixture")
    log = StageLog(quiet=True)
    first = track_stage(entries["letvic_tiny"], "sha-a", lambda: load_model(weights, "cpu"), data, "val", 0,
                        tmp_path / "out", "cpu", log, progress=False)
    (first.folder / "metrics.json").write_text(json.dumps({"metrics": {"mAP": 0.5}}))
    twin = track_stage(entries["letvic_tiny_cec_global"], "sha-a", _never, data, "val", 0, tmp_path / "out", "cpu",
                       log, progress=False)
    assert twin.folder != first.folder and twin.key == first.key and twin.frames == first.frames
    assert twin.tracking.read_text() == first.tracking.read_text()
    assert (twin.folder / "metrics.json").is_file()  # its evaluation comes along (same key)
    assert log.records[-1].cached and "letvic_tiny" in log.records[-1].what
    other = track_stage(entries["letvic_tiny_cec_none"], "sha-b", lambda: load_model(weights, "cpu"), data, "val",
                        0, tmp_path / "out", "cpu", log, progress=False)
    assert not log.records[-1].cached and other.key != first.key  # other weights: a run of their own


def test_letvic_ab3dmot_runs_letvics_weights_under_its_own_key(tmp_path):
    import torch

    from letvic.baselines.letvic_detector import LETVICDetector
    from letvic.models.config import tiny
    from letvic.models.letvic import LETVIC
    from letvic.suite.cache import stage_key
    from letvic.suite.tracking import TRACK_VERSION, track_key_parts

    torch.manual_seed(0)
    model = LETVIC(tiny()).eval()
    with torch.no_grad():
        for head in model.heads.cls:  # scores spread over (0, 1): detections and births in every frame
            head.out.bias += 1.5
            head.out.weight *= 8.0
    entries = {e.name: e for e in model_entries("tiny", tmp_path)}
    data = SuiteDataset(DataKind.MAIN, FIXTURE, "fixture")
    log = StageLog(quiet=True)
    out = tmp_path / "out"
    own = track_stage(entries["letvic_tiny"], "sha-a", lambda: model, data, "val", 0, out, "cpu", log, progress=False)
    # the other kinds' keys are what they were before the diagnostic row (their caches stay valid)
    assert own.key == stage_key("track", TRACK_VERSION, checkpoint="sha-a", data="fixture", split="val",
                                latency_ms=0, device="cpu")
    assert track_key_parts(entries["letvic_tiny"]) == track_key_parts(entries["pointpillars_tiny_late"]) == {}
    diag = track_stage(entries["letvic_tiny_ab3dmot"], "sha-a", lambda: LETVICDetector(model), data, "val", 0, out,
                       "cpu", log, progress=False)
    assert diag.key != own.key and not log.records[-1].cached  # the same weights, yet not a copy of LET-VIC's run
    assert diag.folder == out / "track" / "main" / "letvic_tiny_ab3dmot" / "0ms"
    assert json.loads(diag.detection.read_text())["results"]  # boxes in it: the equality below is not trivial
    assert diag.detection.read_text() == own.detection.read_text()  # LET-VIC's detections ...
    assert diag.tracking.read_text() != own.tracking.read_text()  # ... AB3DMOT's tracks
    assert diag.frames == own.frames == 3 and diag.vehicle_only_frames == own.vehicle_only_frames == 1
    assert json.loads((diag.folder / "track.key.json").read_text())["inputs"]["tracker"] == "ab3dmot"
    again = track_stage(entries["letvic_tiny_ab3dmot"], "sha-a", _never, data, "val", 0, out, "cpu", log,
                        progress=False)
    assert again.key == diag.key and log.records[-1].cached and "(the same weights" not in log.records[-1].what


# ---------------------------------------------------------------------------------------------- issue 18
# a cached run is trusted only as far as it checks out: a corrupt or edited entry is re-computed and counted

@pytest.fixture(scope="module")
def tiny_run():
    """A real tracking run of a random tiny LET-VIC over the fixture's val split (computed once)."""
    import torch

    from letvic.data.formats import open_dataset
    from letvic.models.config import tiny
    from letvic.models.letvic import LETVIC
    from letvic.suite.tracking import run_model

    torch.manual_seed(0)
    entry = next(e for e in model_entries("tiny", Path("unused")) if e.name == "letvic_tiny")
    return run_model(entry, LETVIC(tiny()).eval(), open_dataset(FIXTURE, split="val"), False)


@pytest.fixture
def tracked(monkeypatch, tiny_run):
    """The track stage with that run as its model's output (no model runs: the stage's own logic is tested)."""
    import letvic.suite.tracking as tracking

    monkeypatch.setattr(tracking, "run_model", lambda entry, model, ds, progress: tiny_run)


def _track(tmp_path, log, get=lambda: "model"):
    entries = {e.name: e for e in model_entries("tiny", tmp_path)}
    data = SuiteDataset(DataKind.MAIN, FIXTURE, "fixture")
    return track_stage(entries["letvic_tiny"], "sha-a", get, data, "val", 0, tmp_path / "out", "cpu", log,
                       progress=False)


def test_a_run_records_the_digests_of_its_results_files(tmp_path, tracked):
    from letvic.suite.cache import file_sha256

    run = _track(tmp_path, StageLog(quiet=True))
    info = json.loads((run.folder / "run.json").read_text())
    assert info["sha256"] == {"tracking.json": file_sha256(run.tracking), "detection.json": file_sha256(run.detection)}
    assert not list(run.folder.glob(".*.tmp"))  # temporaries renamed or removed


@pytest.mark.parametrize("damage, why", [
    (lambda f: (f / "run.json").write_text(json.dumps({"frames": "many", "vehicle_only_frames": 0,
                                                        "ms_per_frame": 1.0})), "'frames'"),
    (lambda f: (f / "run.json").write_text(json.dumps({"frames": 3, "vehicle_only_frames": 9, "ms_per_frame": 1.0})),
     "'vehicle_only_frames'"),
    (lambda f: (f / "run.json").write_text('{"frames": NaN, "vehicle_only_frames": 0, "ms_per_frame": 1}'), "'frames'"),
    (lambda f: (f / "run.json").write_bytes(b"\xff\xfe{"), "UnicodeDecodeError"),
    (lambda f: (f / "run.json").write_text("[" * 100_000 + "]" * 100_000), "RecursionError"),
    (lambda f: (f / "run.json").write_text("[1, 2]"), "expected a JSON object"),
    (lambda f: (f / "tracking.json").write_text(json.dumps({"meta": {}, "results": {}})),  # valid, edited
     "tracking.json is not the file this run wrote"),
    (lambda f: (f / "detection.json").unlink(), None),  # missing: simply not cached (nothing to count)
    (lambda f: (f / "track.key.json").write_text("{not json"), "JSONDecodeError"),
])
def test_a_damaged_cached_run_is_tracked_again_and_counted(tmp_path, tracked, caplog, damage, why):
    log = StageLog(quiet=True)
    first = _track(tmp_path, log)
    assert json.loads(first.detection.read_text())["results"]
    good = {name: (first.folder / name).read_text() for name in ("tracking.json", "detection.json")}
    damage(first.folder)
    with caplog.at_level("WARNING", logger="letvic.suite"):
        again = _track(tmp_path, log)
    assert not log.records[-1].cached  # tracked again, not read back
    assert (again.frames, again.vehicle_only_frames) == (first.frames, first.vehicle_only_frames) == (3, 1)
    assert {name: (again.folder / name).read_text() for name in good} == good  # the same run, written whole
    if why is None:
        assert log.invalid == []
    else:
        assert len(log.invalid) == 1 and why in log.invalid[0].why and log.invalid[0].stage == "track"
        assert sum("re-computing" in r.getMessage() for r in caplog.records) == 1
    _track(tmp_path, log, get=_never)
    assert log.records[-1].cached and len(log.invalid) == (0 if why is None else 1)  # trusted again


def test_a_run_written_before_digests_is_still_trusted(tmp_path, tracked):
    log = StageLog(quiet=True)
    first = _track(tmp_path, log)
    info = json.loads((first.folder / "run.json").read_text())
    del info["sha256"]
    (first.folder / "run.json").write_text(json.dumps(info))
    again = _track(tmp_path, log, get=_never)
    assert log.records[-1].cached and log.invalid == [] and again.frames == first.frames


def test_tracking_and_detection_files_appear_together(tmp_path, tracked, monkeypatch):
    """A failure while writing the detection file leaves no tracking file, no run.json and no key."""
    import letvic.eval.results as results

    real = results.write_results

    def failing(path, res):
        if res.kind.value == "detection":
            raise OSError(28, "No space left on device")
        return real(path, res)

    monkeypatch.setattr(results, "write_results", failing)
    with pytest.raises(OSError):
        _track(tmp_path, StageLog(quiet=True))
    folder = tmp_path / "out" / "track" / "main" / "letvic_tiny" / "0ms"
    assert sorted(p.name for p in folder.iterdir()) == []
