"""Track stage: one model x dataset x latency -> tracking and detection results files (cached).

LET-VIC / LET-V run through :func:`letvic.engine.inference.track_dataset`; PointPillars, and
"LET-VIC detections + AB3DMOT" (:class:`letvic.baselines.letvic_detector.LETVICDetector` around a
LET-VIC checkpoint), through :func:`letvic.baselines.pipeline.detect_and_track` (AB3DMOT, default
tracker config), imported here lazily. The output folder ``out/track/<dataset>/<model>/<latency>ms/``
holds ``tracking.json``, ``detection.json`` (nuScenes results files, world frame), ``run.json``
(frames, vehicle-only frames, ms per frame) and the stage key (checkpoint sha256, dataset key,
split, latency, device; and ``tracker="ab3dmot"`` for a LET-VIC checkpoint tracked by AB3DMOT,
which runs ``letvic_small``'s weights differently - the other kinds' keys are unchanged). A model
whose weights another model of the suite already ran there (the same key) gets a copy of that run
instead of a second one.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from letvic.suite.cache import StageLog, is_fresh, mark_done, stage_key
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
    """The model behind a checkpoint: a LETVIC, a PointPillars detector, or (``LETVIC_AB3DMOT``) a
    LETVIC wrapped as a per-frame detector (:class:`~letvic.baselines.letvic_detector.LETVICDetector`)."""
    if entry.kind is ModelKind.POINTPILLARS:
        from letvic.baselines.pipeline import load_detector

        return load_detector(path, device)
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
    if is_fresh(folder, "track", key) and tracking.is_file() and detection.is_file() and run_file.is_file():
        log.cached("track", what)
    elif (twin := _twin_folder(folder, key)) is not None:
        shutil.copytree(twin, folder, dirs_exist_ok=True)  # results, run info, keys (and its evaluation)
        log.cached("track", f"{what} (the same weights' run, {twin.parent.name})")
    else:
        from letvic.data.formats import open_dataset
        from letvic.eval.results import results_from_predictions, write_results

        start = time.perf_counter()
        ds = open_dataset(dataset.root, split=split, latency_ms=float(latency_ms))
        run = run_model(entry, get_model(), ds, progress)
        folder.mkdir(parents=True, exist_ok=True)
        write_results(tracking, results_from_predictions(run.tracking, "tracking"))
        write_results(detection, results_from_predictions(run.detection, "detection"))
        run_file.write_text(json.dumps({"frames": run.frames, "vehicle_only_frames": run.vehicle_only_frames,
                                        "ms_per_frame": run.ms_per_frame, "seconds": run.seconds}, indent=2))
        mark_done(folder, "track", key, checkpoint=checkpoint_sha256, data=str(dataset.root), split=split,
                  latency_ms=latency_ms, device=device, **extra)
        log.ran("track", what, start)
    info = json.loads(run_file.read_text())
    return TrackOutput(folder, key, tracking, detection, int(info["frames"]), int(info["vehicle_only_frames"]),
                       float(info["ms_per_frame"]))
