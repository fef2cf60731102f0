"""Tracking by detection over a dataset: a per-frame detector, then AB3DMOT.

Any detector with the small :class:`FrameDetector` interface can be tracked: the PointPillars
baselines (:class:`~letvic.baselines.pointpillars.detector.PointPillars`) and LET-VIC's own
detections (:class:`~letvic.baselines.letvic_detector.LETVICDetector`, the suite's diagnostic row
"LET-VIC detections + AB3DMOT"), FFNet and V2VNet (:mod:`letvic.baselines.ffnet`,
:mod:`letvic.baselines.v2vnet`). :func:`load_detector` rebuilds a PointPillars detector from a
weights file written by ``letvic train --model pointpillars`` (its configuration travels in the
metadata); :func:`load_frame_detector` takes any kind of checkpoint (by its ``architecture``). :func:`detect_and_track`
runs a detector over every sequence of an :class:`~letvic.data.spd_reader.SPDDataset` (time order,
the detector reset and a fresh tracker per sequence) and returns the same
:class:`~letvic.engine.inference.InferenceRun` as LET-VIC's ``track_dataset``, so the results files
and metrics are produced the same way.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import torch
from tqdm.auto import tqdm

from letvic.baselines.ab3dmot.tracker import AB3DMOT, AB3DMOTConfig
from letvic.baselines.pointpillars.config import PointPillarsConfig
from letvic.baselines.pointpillars.detector import PointPillars
from letvic.data.objects import Detections
from letvic.data.spd_reader import SPDDataset
from letvic.data.structures import CooperativeFrame
from letvic.engine.checkpoint import check_state_dict, load_weights
from letvic.engine.inference import InferenceRun
from letvic.errors import DataFormatError
from letvic.eval.protocol import SPD_NUSCENES_V1
from letvic.eval.results import FramePredictions
from letvic.overrides import from_dict

#: the architecture name written into the checkpoint metadata by training
ARCHITECTURE = "pointpillars"
#: detections scoring below this are not given to AB3DMOT by default (the detection results keep them):
#: every detection starts a track, so the hundreds of low-score boxes a detector reports for mAP would
#: cost AB3DMOT ~10x the time (200 vs 26 ms per frame at 300 vs 90 boxes) for tracks that never reach min_hits
DEFAULT_TRACKING_MIN_SCORE = 0.1


@runtime_checkable
class FrameDetector(Protocol):
    """What :func:`detect_and_track` needs of a detector: one call per frame, in time order.

    ``eval()`` puts it in inference mode; ``reset()`` is called at the start of every sequence
    (a detector that keeps state across frames, e.g. LET-VIC's track queries, restarts it; a
    single-frame one does nothing); ``detect(frame)`` returns the frame's scored boxes in the
    vehicle LiDAR frame (metres, radians); ``vehicle_only(frame)`` says whether that frame was
    detected from the vehicle sweep alone (no infrastructure sweep, or a detector that never reads
    one; counted as ``InferenceRun.vehicle_only_frames``).
    """

    def eval(self) -> object: ...

    def reset(self) -> None: ...

    def detect(self, frame: CooperativeFrame) -> Detections: ...

    def vehicle_only(self, frame: CooperativeFrame) -> bool: ...


def _load_baseline(path: str | Path, device: torch.device | str, architecture: str, config_type: type,
                   model_type: type) -> torch.nn.Module:
    """A baseline detector (in eval mode) whose configuration travels in the metadata under ``architecture``.

    Raises:
        DataFormatError: not a checkpoint of that architecture, an invalid / unbuildable configuration,
            or a missing / mis-shaped tensor.
    """
    tensors, meta = load_weights(path)
    arch = meta.get("architecture", "letvic")
    if arch != architecture or architecture not in meta:
        raise DataFormatError(path, f"not a {model_type.__name__} checkpoint (architecture {arch!r}; expected "
                                    f"{architecture!r} with a {architecture!r} configuration)",
                              field="metadata.letvic.architecture")
    try:
        cfg = from_dict(config_type, meta[architecture])
    except (ValueError, TypeError, KeyError) as exc:  # ConfigError is a ValueError
        raise DataFormatError(path, f"invalid {model_type.__name__} configuration ({exc})",
                              field=f"metadata.letvic.{architecture}") from None
    try:  # a stored configuration that parses but does not build is bad input too
        model = model_type(cfg)
    except (ValueError, TypeError, RuntimeError, ZeroDivisionError, IndexError) as exc:
        raise DataFormatError(path, f"its {model_type.__name__} configuration does not build ({type(exc).__name__}: "
                              f"{str(exc).strip().splitlines()[0][:200] if str(exc).strip() else ''})",
                              field=f"metadata.letvic.{architecture}") from None
    check_state_dict(path, tensors, model)  # a missing / mis-shaped tensor is named, in one line
    model.load_state_dict(tensors)
    return model.to(device).eval()


def load_detector(path: str | Path, device: torch.device | str = "cpu") -> PointPillars:
    """A PointPillars detector (in eval mode) from a weights file written by training.

    Raises:
        DataFormatError: if the file is not a PointPillars checkpoint (e.g. a LET-VIC one).
    """
    return _load_baseline(path, device, ARCHITECTURE, PointPillarsConfig, PointPillars)


def load_frame_detector(path: str | Path, device: torch.device | str = "cpu") -> FrameDetector:
    """A :class:`FrameDetector` (in eval mode) from a weights file written by training, by its
    ``architecture`` metadata: PointPillars (:func:`load_detector`), FFNet or V2VNet (their detectors),
    else LET-VIC / LET-V: a :class:`~letvic.baselines.letvic_detector.LETVICDetector` (the model's own
    detections).

    Raises:
        DataFormatError: an unreadable file, or a baseline checkpoint that does not load.
        ConfigError: a LET-VIC checkpoint without its model configuration.
    """
    from letvic.engine.checkpoint import load_metadata

    arch = load_metadata(path).get("architecture", "letvic")
    if arch == ARCHITECTURE:
        return load_detector(path, device)
    if arch == "ffnet":
        from letvic.baselines.ffnet import FFNet, FFNetConfig

        return _load_baseline(path, device, arch, FFNetConfig, FFNet)
    if arch == "v2vnet":
        from letvic.baselines.v2vnet import V2VNet, V2VNetConfig

        return _load_baseline(path, device, arch, V2VNetConfig, V2VNet)
    from letvic.baselines.letvic_detector import LETVICDetector
    from letvic.engine.trainer import load_model

    return LETVICDetector(load_model(path, device)).eval()


@torch.no_grad()
def detect_and_track(detector: FrameDetector, dataset: SPDDataset, tracker: AB3DMOTConfig | None = None,
                     progress: bool = True) -> InferenceRun:
    """Detect every frame of ``dataset`` and track the detections with AB3DMOT, sequence by sequence.

    Args:
        detector: any :class:`FrameDetector` (put in eval mode here; reset at each sequence start).
        dataset: the frames (latency and calibration as the dataset pairs them).
        tracker: AB3DMOT parameters, including the tracking frame and ``min_score`` (default: DAIR-V2X's,
            vehicle frame, ``min_score`` = :data:`DEFAULT_TRACKING_MIN_SCORE`).
        progress: show a progress bar.

    Returns:
        the run: ``tracking`` (confirmed tracks per frame, at most the protocol's 500 boxes, best
        scores kept, ``capped_frames`` counted), ``detection`` (the detector's boxes per frame),
        ``frames``, ``vehicle_only_frames`` (``detector.vehicle_only``: no infrastructure sweep, or a
        vehicle-only detector), ``seconds`` (detection + tracking wall time, excluding data reading).
    """
    detector.eval()
    config = tracker or AB3DMOTConfig(min_score=DEFAULT_TRACKING_MIN_SCORE)
    max_tracks = SPD_NUSCENES_V1.max_boxes_per_sample
    run = InferenceRun()
    bar = tqdm(total=len(dataset), desc="detect+track", unit="frame", disable=not progress, dynamic_ncols=True)
    for indices in dataset.sequences().values():
        ab3dmot = AB3DMOT(config)
        detector.reset()
        for index in indices:
            frame = dataset[index]
            pose = frame.vehicle.T_world_from_lidar
            t0 = time.perf_counter()
            detections = detector.detect(frame)
            tracks = ab3dmot.step(detections, pose)
            run.seconds += time.perf_counter() - t0
            run.frames += 1
            run.vehicle_only_frames += bool(detector.vehicle_only(frame))
            if len(tracks) > max_tracks:
                tracks = tracks.select(np.argsort(-tracks.scores, kind="stable")[:max_tracks])
                run.capped_frames += 1
            run.tracking.append(FramePredictions.from_tracked(frame.frame_id, tracks, pose))
            run.detection.append(FramePredictions.from_detections(frame.frame_id, detections, pose))
            bar.update(1)
            bar.set_postfix(ms=f"{run.ms_per_frame:.0f}", veh_only=run.vehicle_only_frames)
    bar.close()
    return run
