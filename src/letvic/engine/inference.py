"""Inference over a dataset: every sequence streamed through ``LETVIC.step`` with the score lifecycle.

Produces per-frame :class:`~letvic.eval.results.FramePredictions` for both results files:
tracking (the reported tracks with their ids) and detection (every query above a low score, the
detector's view for mAP). A frame whose infrastructure sweep is missing runs vehicle-only (the
model's own fallback) and is counted.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm.auto import tqdm

from letvic.data.formats import CooperativeDataset
from letvic.errors import ConfigError
from letvic.eval.protocol import SPD_NUSCENES_V1
from letvic.eval.results import FramePredictions
from letvic.models.letvic import LETVIC
from letvic.models.lifecycle import Lifecycle
from letvic.overrides import apply_overrides

#: the detection results file keeps the queries scoring at least this (a low score: mAP integrates the
#: whole precision-recall curve)
DEFAULT_MIN_DETECTION_SCORE = 0.05
#: at most this many detections per frame in the detection results file (best scores kept)
DEFAULT_MAX_DETECTIONS = 300


@dataclass
class InferenceRun:
    """What :func:`track_dataset` produced.

    Attributes:
        tracking: per-frame reported tracks (ids unique within a sequence: the state restarts per sequence).
        detection: per-frame scored boxes of all queries above ``min_detection_score``.
        frames: frames processed. vehicle_only_frames: frames without an infrastructure sweep.
        capped_frames: frames that reported more than ``max_tracks`` tracks (best ones kept).
        seconds: wall time of the model steps (excluding data reading).
    """

    tracking: list[FramePredictions] = field(default_factory=list)
    detection: list[FramePredictions] = field(default_factory=list)
    frames: int = 0
    vehicle_only_frames: int = 0
    capped_frames: int = 0
    seconds: float = 0.0

    @property
    def ms_per_frame(self) -> float:
        return 1000.0 * self.seconds / max(1, self.frames)


def with_tracking_overrides(model: LETVIC, overrides: list[str]) -> LETVIC:
    """The model with ``tracking.KEY=VALUE`` overrides of its inference lifecycle (``TrackingConfig``);
    any other key is refused (it would not match the trained weights)."""
    if not overrides:
        return model
    bad = [o for o in overrides if not o.startswith("tracking.")]
    if bad:
        raise ConfigError(f"--set {bad[0]!r}: only tracking.* keys (the inference lifecycle) can be changed "
                          "on a trained checkpoint")
    model.cfg = apply_overrides(model.cfg, list(overrides))
    for item in overrides:
        key = item.partition("=")[0].strip()
        check_tracking_range(f"--set {key}", key.rsplit(".", 1)[-1],
                             getattr(model.cfg.tracking, key.split(".", 1)[1], None))
    return model


def check_tracking_range(where: str, name: str, value) -> None:
    """Refuse a ``TrackingConfig`` value outside its meaning (``where`` names it in the message): scores,
    probabilities, ratios, IoUs and gains in [0, 1], decays in [0, 1); ``detection_classes`` and
    ``track_classes`` >= 1; radii,
    distances and other counts >= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if name.endswith(("_score", "_prob", "_ratio", "_iou", "_gain")) and not 0.0 <= value <= 1.0:
        raise ConfigError(f"{where}: expected a value in [0, 1], got {value!r}")
    if name.endswith("_decay") and not 0.0 <= value < 1.0:
        raise ConfigError(f"{where}: expected a value in [0, 1), got {value!r}")
    if name in ("detection_classes", "track_classes") and value < 1:
        raise ConfigError(f"{where}: expected a count >= 1 (1: under its reported class only), got {value!r}")
    if value < 0:
        raise ConfigError(f"{where}: expected a value >= 0, got {value!r}")


def frame_predictions(model: LETVIC, out, frame_id: str, T_world_from_veh: np.ndarray,
                      min_detection_score: float = DEFAULT_MIN_DETECTION_SCORE,
                      max_detections: int = DEFAULT_MAX_DETECTIONS,
                      max_tracks: int = SPD_NUSCENES_V1.max_boxes_per_sample,
                      ) -> tuple[FramePredictions, FramePredictions, bool]:
    """One step's entries of both results files: (tracking, detection, capped) for the vehicle frame
    ``frame_id`` at pose ``T_world_from_veh`` (4, 4); ``out`` is the step's ``StepOutput``. ``capped``: the
    frame reported more than ``max_tracks`` tracks (its best-scoring ones are kept)."""
    classes = model.cfg.classes
    tracking_cfg = model.cfg.tracking
    tracks = out.tracked_objects(classes, tracking_cfg.track_classes)
    capped = len(tracks) > max_tracks
    if capped:
        tracks = tracks.select(np.argsort(-tracks.scores, kind="stable")[:max_tracks])
    detections = out.detections(classes, min_detection_score, max_detections, tracking_cfg.duplicate_radius,
                                tracking_cfg.detection_classes, tracking_cfg.duplicate_min_m)
    return (FramePredictions.from_tracked(frame_id, tracks, T_world_from_veh),
            FramePredictions.from_detections(frame_id, detections, T_world_from_veh), capped)


@torch.no_grad()
def track_dataset(model: LETVIC, dataset: CooperativeDataset, progress: bool = True,
                  min_detection_score: float = DEFAULT_MIN_DETECTION_SCORE,
                  max_detections: int = DEFAULT_MAX_DETECTIONS,
                  max_tracks: int = SPD_NUSCENES_V1.max_boxes_per_sample,
                  sequences: list[str] | None = None, meter=None) -> InferenceRun:
    """Run the model over every sequence of ``dataset`` (in time order), state reset per sequence.

    A results file may hold at most ``max_tracks`` boxes per frame (the protocol's limit): a frame
    reporting more keeps its best-scoring tracks (the others stay alive in the model's state).
    ``sequences``: only these sequence ids of the dataset (None: all; an unknown id is a ConfigError).
    ``meter``: a :class:`~letvic.engine.message_settings.MessageMeter` that measures the message of every
    infrastructure sweep used (outside the timed step).
    """
    model.eval()
    lifecycle = Lifecycle(model.cfg.tracking)
    run = InferenceRun()
    chosen = dataset.sequences()
    if sequences is not None:
        unknown = sorted(set(sequences) - set(chosen))
        if unknown:
            raise ConfigError(f"sequences {unknown} are not in the dataset (it has {sorted(chosen)})")
        chosen = {s: chosen[s] for s in sequences}
    total = sum(len(v) for v in chosen.values())
    bar = tqdm(total=total, desc="track", unit="frame", disable=not progress, dynamic_ncols=True)
    for indices in chosen.values():
        state = model.initial_state()
        for index in indices:
            frame = dataset[index]
            t0 = time.perf_counter()
            out = model.step(frame, state, lifecycle)
            run.seconds += time.perf_counter() - t0
            state = out.state
            run.frames += 1
            run.vehicle_only_frames += frame.infrastructure is None or not model.cfg.use_infrastructure
            if meter is not None and frame.infrastructure is not None and model.cfg.use_infrastructure:
                meter.measure(frame.infrastructure)
            tracking, detection, capped = frame_predictions(
                model, out, frame.frame_id, frame.vehicle.T_world_from_lidar, min_detection_score, max_detections,
                max_tracks)
            run.tracking.append(tracking)
            run.detection.append(detection)
            run.capped_frames += capped
            bar.update(1)
            bar.set_postfix(ms=f"{run.ms_per_frame:.0f}", veh_only=run.vehicle_only_frames)
    bar.close()
    return run
