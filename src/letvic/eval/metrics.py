"""Typed metric results and the two entry points, :func:`evaluate_detection` and
:func:`evaluate_tracking`.

Both apply the protocol's per-class range filter (ours, :mod:`letvic.eval.filtering`) to GT and
predictions alike, then hand the boxes to :mod:`letvic.eval.devkit`, which runs nuscenes-devkit's
algorithm layer. Predictions are needed for no frame: a GT frame without results counts as a frame
with no predicted boxes (``frames_without_results`` says how many); a results sample token that is
not a GT frame is an error.

Values follow the devkit: AP per class and threshold, mAP = mean over classes and thresholds; TP
errors ATE (m), ASE (1 - IoU), AOE (rad), AVE (m/s) at the TP threshold, 1.0 when the class has no
match above the minimum recall, NaN where not applicable (traffic cones: AOE, AVE); mean TP errors
ignore NaN. Tracking: AMOTA, AMOTP (m), MOTA, MOTP (m), recall, IDS, FRAG, ... per class; over
classes the counts are summed and the rest averaged, ignoring classes without GT (NaN).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields

import numpy as np

from letvic.errors import DataFormatError
from letvic.eval.filtering import in_class_range
from letvic.eval.ground_truth import GroundTruth, GroundTruthFrame
from letvic.eval.protocol import SPD_NUSCENES_V1, EvalProtocol
from letvic.eval.results import ResultKind, Results, SampleBoxes

#: The devkit's tracking metric names (``nuscenes.eval.tracking.constants.TRACKING_METRICS``).
TRACKING_METRIC_NAMES: tuple[str, ...] = (
    "amota", "amotp", "recall", "motar", "gt", "mota", "motp", "mt", "ml", "faf", "tp", "fp", "fn",
    "ids", "frag", "tid", "lgd",
)


def _nanmean(values) -> float:
    arr = np.asarray(list(values), dtype=float)
    if arr.size == 0 or np.all(np.isnan(arr)):
        return float("nan")
    return float(np.nanmean(arr))


def _json_float(v: float) -> float | None:
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


@dataclass(frozen=True)
class DetectionClassMetrics:
    """Detection metrics of one class.

    Attributes:
        name: our class name.
        ap_by_threshold: matching threshold (m) -> AP in [0, 1].
        ate, ase, aoe, ave: TP errors at the TP threshold (m, 1 - IoU, rad, m/s); NaN = n/a.
        num_gt, num_pred: boxes of this class after range filtering.
    """

    name: str
    ap_by_threshold: dict[float, float]
    ate: float
    ase: float
    aoe: float
    ave: float
    num_gt: int
    num_pred: int

    @property
    def ap(self) -> float:
        """AP averaged over the matching thresholds."""
        return float(np.mean(list(self.ap_by_threshold.values())))

    def to_json(self) -> dict:
        return {
            "AP": self.ap,
            "AP_by_threshold": {f"{k:g}": v for k, v in self.ap_by_threshold.items()},
            "ATE": _json_float(self.ate), "ASE": _json_float(self.ase),
            "AOE": _json_float(self.aoe), "AVE": _json_float(self.ave),
            "num_gt": self.num_gt, "num_pred": self.num_pred,
        }


@dataclass(frozen=True)
class DetectionMetrics:
    """Detection metrics of one results file.

    Attributes:
        protocol: the protocol's name.
        per_class: class -> its metrics, in protocol order.
        frames: evaluated GT frames.
        frames_without_results: GT frames the results file has no entry for.
        eval_time_s: wall time of the evaluation.
    """

    protocol: str
    per_class: dict[str, DetectionClassMetrics]
    frames: int
    frames_without_results: int
    eval_time_s: float

    @property
    def classes(self) -> tuple[str, ...]:
        return tuple(self.per_class)

    @property
    def mAP(self) -> float:  # noqa: N802 - the metric's name
        """Mean over classes of the per-class AP (itself a mean over thresholds)."""
        return float(np.mean([c.ap for c in self.per_class.values()])) if self.per_class else 0.0

    def mean_tp_error(self, name: str) -> float:
        """Mean over classes of TP error ``name`` ("ate", "ase", "aoe", "ave"), ignoring NaN."""
        return _nanmean(getattr(c, name) for c in self.per_class.values())

    def to_json(self) -> dict:
        return {
            "protocol": self.protocol,
            "mAP": self.mAP,
            **{k.upper(): _json_float(self.mean_tp_error(k)) for k in ("ate", "ase", "aoe", "ave")},
            "per_class": {k: v.to_json() for k, v in self.per_class.items()},
            "frames": self.frames,
            "frames_without_results": self.frames_without_results,
            "eval_time_s": self.eval_time_s,
        }


@dataclass(frozen=True)
class TrackingClassMetrics:
    """Tracking metrics of one class (or over classes), the devkit's names; NaN = undefined.

    Attributes:
        amota, amotp: averaged over recall thresholds (AMOTP in metres).
        recall, motar: at the threshold of best MOTA.
        mota, motp: CLEAR MOT (MOTP in metres), at the threshold of best MOTA.
        gt, tp, fp, fn, ids, frag, mt, ml: counts at that threshold.
        faf: false alarms per 100 frames (the devkit's ``faf`` multiplies by 100); tid, lgd: track
            initialisation duration, longest gap duration in "seconds" of the devkit's fixed
            0.5 s per frame (nuScenes' 2 Hz): at SPD's 10 Hz divide by 5 for real seconds.
    """

    amota: float
    amotp: float
    recall: float
    motar: float
    gt: float
    mota: float
    motp: float
    mt: float
    ml: float
    faf: float
    tp: float
    fp: float
    fn: float
    ids: float
    frag: float
    tid: float
    lgd: float

    def to_json(self) -> dict:
        return {f.name.upper(): _json_float(float(getattr(self, f.name))) for f in fields(self)}


@dataclass(frozen=True)
class TrackingMetrics:
    """Tracking metrics of one results file.

    Attributes:
        protocol: the protocol's name.
        per_class: class -> metrics, in protocol order.
        mean: over classes (counts summed, others averaged ignoring NaN).
        frames, frames_without_results, eval_time_s: as in :class:`DetectionMetrics`.
    """

    protocol: str
    per_class: dict[str, TrackingClassMetrics]
    mean: TrackingClassMetrics
    frames: int
    frames_without_results: int
    eval_time_s: float

    def to_json(self) -> dict:
        return {
            "protocol": self.protocol,
            **self.mean.to_json(),
            "per_class": {k: v.to_json() for k, v in self.per_class.items()},
            "frames": self.frames,
            "frames_without_results": self.frames_without_results,
            "eval_time_s": self.eval_time_s,
        }


def _filtered_inputs(
    gt: GroundTruth, results: Results, protocol: EvalProtocol, kind: str
) -> tuple[list[GroundTruthFrame], dict[str, SampleBoxes], int]:
    """Range-filtered GT frames and predictions (dict by token), plus the count of missing frames."""
    unknown = [t for t in results.samples if t not in gt.frames]
    if unknown:
        raise DataFormatError(
            "results", f"{len(unknown)} sample tokens are not frames of the evaluated split, e.g. "
            f"{unknown[:3]}", field="sample_token",
        )
    class_range = {c: protocol.class_range[c] for c in protocol.classes(kind)}
    gt_frames = []
    preds = {}
    missing = 0
    for token, f in gt.frames.items():
        gt_frames.append(f.in_class_range(class_range))
        sample = results.samples.get(token)
        if sample is None:
            missing += 1
            continue
        preds[token] = sample.select(in_class_range(sample.boxes, sample.class_name, f.ego_translation, class_range))
    return gt_frames, preds, missing


def evaluate_detection(
    gt: GroundTruth,
    results: Results,
    protocol: EvalProtocol = SPD_NUSCENES_V1,
    classes: tuple[str, ...] | None = None,
    workers: int = 1,
) -> DetectionMetrics:
    """nuScenes detection metrics of ``results`` against ``gt``.

    Args:
        gt: :class:`~letvic.eval.ground_truth.GroundTruth` of the split.
        results: :class:`~letvic.eval.results.Results`; tracking results are scored as detections
            with their per-box score.
        protocol: the evaluation protocol.
        classes: classes to score (default: the protocol's detection classes). Tracking results can
            only hold tracking classes, so the CLI scores them over ``protocol.tracking_classes``.
        workers: processes for the devkit's accumulations (the result does not depend on it).

    Raises:
        DataFormatError: a results sample token is not a GT frame.
    """
    from letvic.eval import devkit  # imports nuscenes: only when metrics are computed

    start = time.perf_counter()
    if results.kind is ResultKind.TRACKING:
        results = results.as_detection()
    classes = tuple(protocol.detection_classes if classes is None else classes)
    gt_frames, preds, missing = _filtered_inputs(gt, results, protocol, "detection")
    per_class = devkit.run_detection(
        [f.as_sample_boxes() for f in gt_frames], preds, {f.sample_token: f.ego_translation for f in gt_frames},
        classes, protocol, workers=workers,
    )
    return DetectionMetrics(protocol.name, per_class, len(gt_frames), missing, time.perf_counter() - start)


def evaluate_tracking(
    gt: GroundTruth, results: Results, protocol: EvalProtocol = SPD_NUSCENES_V1, workers: int = 1
) -> TrackingMetrics:
    """nuScenes tracking metrics (tracking_nips_2019 algorithm) of tracking ``results``.

    ``workers`` processes share the per-class accumulations (the result does not depend on it).

    Raises:
        ValueError: ``results`` is a detection results file.
        DataFormatError: a results sample token is not a GT frame.
    """
    from letvic.eval import devkit  # imports nuscenes: only when metrics are computed

    if results.kind is not ResultKind.TRACKING:
        raise ValueError("tracking metrics need a tracking results file (entries with tracking_id)")
    start = time.perf_counter()
    gt_frames, preds, missing = _filtered_inputs(gt, results, protocol, "tracking")
    per_class, mean = devkit.run_tracking(gt_frames, preds, protocol.tracking_classes, protocol, workers=workers)
    return TrackingMetrics(protocol.name, per_class, mean, len(gt_frames), missing, time.perf_counter() - start)


def evaluate(
    gt: GroundTruth,
    results: Results,
    protocol: EvalProtocol = SPD_NUSCENES_V1,
    workers: int = 1,
) -> tuple[DetectionMetrics, TrackingMetrics | None]:
    """Everything a results file yields, with one pool of ``workers`` processes for all the devkit's
    accumulations: detection metrics (over the classes of the file's kind) and, for tracking
    results, tracking metrics. The same numbers as :func:`evaluate_detection` (with
    ``classes=protocol.classes(results.kind.value)``) and :func:`evaluate_tracking`; both
    ``eval_time_s`` are the wall time of this whole call.
    """
    from letvic.eval import devkit  # imports nuscenes: only when metrics are computed

    start = time.perf_counter()
    kind = results.kind
    classes = protocol.classes(kind.value)
    det_results = results.as_detection() if kind is ResultKind.TRACKING else results
    d_gt, d_pred, missing = _filtered_inputs(gt, det_results, protocol, "detection")
    det_work = devkit.prepare_detection(
        [f.as_sample_boxes() for f in d_gt], d_pred, {f.sample_token: f.ego_translation for f in d_gt},
        classes, protocol,
    )
    trk_work = None
    if kind is ResultKind.TRACKING:
        t_gt, t_pred, _ = _filtered_inputs(gt, results, protocol, "tracking")
        trk_work = devkit.prepare_tracking(t_gt, t_pred, protocol.tracking_classes, protocol)
    det_out, trk_out = devkit.run(det_work, trk_work, workers)
    elapsed = time.perf_counter() - start
    detection = DetectionMetrics(protocol.name, det_out, len(d_gt), missing, elapsed)
    tracking = None
    if trk_out is not None:
        tracking = TrackingMetrics(protocol.name, trk_out[0], trk_out[1], len(d_gt), missing, elapsed)
    return detection, tracking


def summary_json(detection: DetectionMetrics | None, tracking: TrackingMetrics | None) -> dict:
    """The CLI's one-object summary: ``mAP``, ``AMOTA``, ``AMOTP``, ``MOTA``, ``IDS``, ``per_class``
    (tracking values are null for detection results), plus both full metric blocks."""
    per_class: dict[str, dict] = {}
    if detection is not None:
        for name, m in detection.per_class.items():
            per_class.setdefault(name, {}).update(
                {"AP": m.ap, "ATE": _json_float(m.ate), "ASE": _json_float(m.ase),
                 "AOE": _json_float(m.aoe), "AVE": _json_float(m.ave)}
            )
    if tracking is not None:
        for name, m in tracking.per_class.items():
            per_class.setdefault(name, {}).update(
                {k: _json_float(getattr(m, k.lower())) for k in ("AMOTA", "AMOTP", "MOTA", "MOTP", "RECALL", "IDS", "FRAG")}
            )
    t = tracking.mean if tracking is not None else None
    return {
        "protocol": (detection or tracking).protocol if (detection or tracking) else SPD_NUSCENES_V1.name,
        "mAP": detection.mAP if detection is not None else None,
        "AMOTA": _json_float(t.amota) if t else None,
        "AMOTP": _json_float(t.amotp) if t else None,
        "MOTA": _json_float(t.mota) if t else None,
        "IDS": _json_float(t.ids) if t else None,
        "per_class": per_class,
        "detection": detection.to_json() if detection is not None else None,
        "tracking": tracking.to_json() if tracking is not None else None,
    }
