"""Track stage: one model x dataset x latency -> tracking and detection results files (cached).

LET-VIC / LET-V run through :func:`letvic.engine.inference.track_dataset`; PointPillars, and
"LET-VIC detections + AB3DMOT" (:class:`letvic.baselines.letvic_detector.LETVICDetector` around a
LET-VIC checkpoint), through :func:`letvic.baselines.pipeline.detect_and_track` (AB3DMOT, default
tracker config), imported here lazily. The output folder ``out/track/<dataset>/<model>/<latency>ms/``
holds ``tracking.json``, ``detection.json`` (nuScenes results files, world frame), ``run.json``
(frames, vehicle-only frames, ms per frame, and the SHA-256 of both results files) and the stage key (checkpoint sha256, dataset key,
split, latency, device; and ``tracker="ab3dmot"`` for a LET-VIC checkpoint tracked by AB3DMOT,
which runs ``letvic_small``'s weights differently - the other kinds' keys are unchanged). A model
whose weights another model of the suite already ran there (the same key) gets a copy of that run
instead of a second one.

The three files are written together (temporaries renamed into place once all are written,
:func:`letvic.outputs.write_together`, as ``letvic track`` writes its pair), then the key. A cached run
is trusted only when ``run.json`` holds valid counts and both results files still have the digests it
records (a run written before the digests were recorded is checked for its counts only); otherwise it is
counted in ``StageLog.invalid`` and tracked again (:func:`letvic.suite.cache.read_cached`).
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from letvic.suite.cache import (CacheEntryError, StageLog, entry_number, entry_object, file_sha256, is_fresh,
                                key_path, mark_done, read_cached, stage_key)
from letvic.suite.config import ModelEntry, ModelKind
from letvic.suite.datasets import SuiteDataset

TRACK_VERSION = 1


@dataclass(frozen=True)
class TrackOutput:
    """A tracked run on disk.

    Attributes:
        folder: the stage folder. key: its stage key (the evaluation key builds on it).
        tracking, detection: the results files. frames, vehicle_only_frames: counts.
        ms_per_frame: model time per frame (ms).
    """

    folder: Path
    key: str
    tracking: Path
    detection: Path
    frames: int
    vehicle_only_frames: int
    ms_per_frame: float


def track_folder(out: Path, dataset: SuiteDataset, entry: ModelEntry, latency_ms: int) -> Path:
    return out / "track" / dataset.kind.value / entry.name / f"{int(latency_ms)}ms"


def load_runner(entry: ModelEntry, path: Path, device) -> object:
    """The model behind a checkpoint: a LETVIC, a PointPillars / FFNet / V2VNet detector, or (``LETVIC_AB3DMOT``) a
    LETVIC wrapped as a per-frame detector (:class:`~letvic.baselines.letvic_detector.LETVICDetector`)."""
    if entry.kind is ModelKind.POINTPILLARS:
        from letvic.baselines.pipeline import load_detector

        return load_detector(path, device)
    if entry.kind in (ModelKind.FFNET, ModelKind.V2VNET):
        from letvic.baselines.pipeline import load_frame_detector

        return load_frame_detector(path, device)
    from letvic.engine.trainer import load_model

    if entry.kind is ModelKind.LETVIC_AB3DMOT:
        from letvic.baselines.letvic_detector import LETVICDetector

        return LETVICDetector(load_model(path, device)).eval()
    return load_model(path, device)


def track_key_parts(entry: ModelEntry) -> dict[str, str]:
    """Stage-key parts beyond the weights, data, split, latency and device: ``tracker="ab3dmot"`` for
    a LET-VIC checkpoint tracked by AB3DMOT (its weights are ``letvic_small``'s, so without it the
    key would be LET-VIC's own and the run a copy of it); nothing for the other kinds (their keys,
    and caches, stay as they were)."""
    return {"tracker": "ab3dmot"} if entry.kind is ModelKind.LETVIC_AB3DMOT else {}


def run_model(entry: ModelEntry, model, dataset, progress: bool):
    """An :class:`~letvic.engine.inference.InferenceRun` of ``model`` over a dataset (SPD or V2X-Sim reader)."""
    if entry.kind.tracked_by_ab3dmot:
        from letvic.baselines.pipeline import detect_and_track

        return detect_and_track(model, dataset, tracker=None, progress=progress)
    from letvic.engine.inference import track_dataset

    return track_dataset(model, dataset, progress=progress)


def _twin_folder(folder: Path, key: str) -> Path | None:
    """Another model's finished run of the same stage key (the same weights on the same data, split,
    latency and device - e.g. ``letvic_small_cec_global`` and ``letvic_small``), or None."""
    for other in sorted(folder.parent.parent.glob(f"*/{folder.name}")):
        if other != folder and is_fresh(other, "track", key) and all(
                (other / f).is_file() for f in ("tracking.json", "detection.json", "run.json")):
            return other
    return None


RESULT_FILES = ("tracking.json", "detection.json")


def parse_run_info(obj, folder: Path) -> tuple[int, int, float]:
    """(frames, vehicle_only_frames, ms_per_frame) of a ``run.json`` in ``folder``; :class:`CacheEntryError`
    when a count is not a non-negative integer (vehicle-only frames at most the frames), the time is not a
    finite number >= 0, or a results file does not have the SHA-256 recorded for it."""
    info = entry_object(obj, ("frames", "vehicle_only_frames", "ms_per_frame"))
    frames = entry_number(info, "frames", integer=True, at_least=0)
    vehicle_only = entry_number(info, "vehicle_only_frames", integer=True, at_least=0, at_most=frames)
    ms = entry_number(info, "ms_per_frame", at_least=0)
    digests = info.get("sha256")
    if digests is not None:  # absent in runs written before digests were recorded
        digests = entry_object(digests, RESULT_FILES)
        for name in RESULT_FILES:
            path = folder / name
            if not path.is_file():
                raise CacheEntryError(f"{name} is missing")
            if file_sha256(path) != digests[name]:
                raise CacheEntryError(f"{name} is not the file this run wrote (its SHA-256 differs)")
    return int(frames), int(vehicle_only), float(ms)


def track_stage(entry: ModelEntry, checkpoint_sha256: str, get_model: Callable[[], object], dataset: SuiteDataset,
                split: str, latency_ms: int, out: Path, device: str, log: StageLog, progress: bool) -> TrackOutput:
    """Track ``dataset`` (split ``split``) at ``latency_ms`` with ``entry``'s model, unless cached.

    ``get_model()`` returns the loaded model (called only when the stage runs, so a fully cached suite
    loads no weights).
    """
    folder = track_folder(out, dataset, entry, latency_ms)
    extra = track_key_parts(entry)
    key = stage_key("track", TRACK_VERSION, checkpoint=checkpoint_sha256, data=dataset.key, split=split,
                    latency_ms=int(latency_ms), device=device, **extra)
    what = f"{entry.name} on {dataset.kind.value} @ {latency_ms} ms"
    tracking, detection, run_file = folder / "tracking.json", folder / "detection.json", folder / "run.json"

    def cached_info():
        return read_cached(run_file, "track", log, lambda obj: parse_run_info(obj, folder))

    info = None
    if is_fresh(folder, "track", key, log) and tracking.is_file() and detection.is_file():
        if (info := cached_info()) is not None:
            log.cached("track", what)
    if info is None and (twin := _twin_folder(folder, key)) is not None:
        shutil.copytree(twin, folder, dirs_exist_ok=True)  # results, run info, keys (and its evaluation)
        if (info := cached_info()) is not None:
            log.cached("track", f"{what} (the same weights' run, {twin.parent.name})")
    if info is None:
        from letvic.data.formats import open_dataset
        from letvic.eval.results import results_from_predictions, write_results
        from letvic.outputs import write_together

        start = time.perf_counter()
        ds = open_dataset(dataset.root, split=split, latency_ms=float(latency_ms))
        run = run_model(entry, get_model(), ds, progress)
        folder.mkdir(parents=True, exist_ok=True)
        key_path(folder, "evaluate").unlink(missing_ok=True)  # new results files: their evaluation runs again
        digests: dict[str, str] = {}

        def results_writer(name: str, results):
            def write(tmp: Path) -> None:
                write_results(tmp, results)
                digests[name] = file_sha256(tmp)
            return write

        info_json = {"frames": run.frames, "vehicle_only_frames": run.vehicle_only_frames,
                     "ms_per_frame": run.ms_per_frame, "seconds": run.seconds, "sha256": digests}
        write_together([
            (tracking, results_writer("tracking.json", results_from_predictions(run.tracking, "tracking"))),
            (detection, results_writer("detection.json", results_from_predictions(run.detection, "detection"))),
            (run_file, lambda tmp: tmp.write_text(json.dumps(info_json, indent=2), encoding="utf-8")),
        ])
        mark_done(folder, "track", key, checkpoint=checkpoint_sha256, data=str(dataset.root), split=split,
                  latency_ms=latency_ms, device=device, **extra)
        log.ran("track", what, start)
        info = (int(run.frames), int(run.vehicle_only_frames), float(run.ms_per_frame))
    return TrackOutput(folder, key, tracking, detection, *info)
