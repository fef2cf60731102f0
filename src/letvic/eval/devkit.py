"""The adapter to nuscenes-devkit: the only module of letvic that imports ``nuscenes``.

It turns our world-frame boxes into the devkit's ``EvalBoxes`` of ``DetectionBox`` / ``TrackingBox``
and calls the devkit's algorithm layer, which needs no nuScenes database:

- detection: ``nuscenes.eval.detection.algo.accumulate`` per class and distance threshold, then
  ``calc_ap`` and ``calc_tp`` (what ``DetectionEval.evaluate`` does);
- tracking: the steps of the devkit's loader ``create_tracks`` (group by scene and timestamp,
  replace each predicted box score by the mean score of its track, then the devkit's own
  ``interpolate_tracks`` on GT and predictions), then ``TrackingEvaluation.accumulate`` per class and
  the aggregation of ``TrackingEval.evaluate`` (threshold of best MOTA for the CLEAR metrics,
  AMOTA / AMOTP averaged over recall thresholds with the protocol's worst values) into the
  devkit's ``TrackingMetrics``.

Devkit quirks handled here:

- ``DetectionBox`` accepts only the 10 nuScenes detection names: our classes are mapped onto them
  (:data:`NUSCENES_NAME`) and back;
- ``TrackingConfig`` sets the module-global list ``TRACKING_NAMES`` (and ``TrackingMetricData.nelem``)
  that ``TrackingBox`` checks: a fresh config is built at the start of every tracking evaluation,
  before any ``TrackingBox``;
- scores must be Python ``float``; every GT sample must be present in the predictions (missing ones
  are given empty lists).

Range filtering is not done here (the algorithm layer does not do it): callers pass filtered boxes.

Speed, without changing a value (each tested against the plain path): the accumulations run in a
pool of forked workers (:func:`run`); sklearn's per-call validation is off in the tracking loop
(:func:`_lean_sklearn`); the GT ids of the devkit's event table are categorical
(:class:`_CategoricalIdEvaluation`).
"""

from __future__ import annotations

import contextlib
import multiprocessing
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sklearn
from nuscenes.eval.common.data_classes import EvalBoxes
from nuscenes.eval.common.utils import center_distance
from nuscenes.eval.detection.algo import accumulate, calc_ap, calc_tp
from nuscenes.eval.detection.constants import DETECTION_NAMES
from nuscenes.eval.detection.data_classes import DetectionBox, DetectionMetricData
from nuscenes.eval.tracking.algo import TrackingEvaluation
from nuscenes.eval.tracking.constants import AVG_METRIC_MAP, MOT_METRIC_MAP
from nuscenes.eval.tracking.data_classes import TrackingBox, TrackingConfig, TrackingMetricData
from nuscenes.eval.tracking.data_classes import TrackingMetrics as NuTrackingMetrics
from nuscenes.eval.tracking.loaders import interpolate_tracks

from letvic.errors import ConfigError
from letvic.eval.ground_truth import GroundTruthFrame
from letvic.eval.metrics import DetectionClassMetrics, TrackingClassMetrics, TRACKING_METRIC_NAMES
from letvic.eval.protocol import EvalProtocol
from letvic.eval.results import SampleBoxes, yaw_to_quaternion

#: Our class -> the nuScenes detection / tracking name it is scored as (and back).
NUSCENES_NAME: Mapping[str, str] = {
    "car": "car",
    "pedestrian": "pedestrian",
    "bicycle": "bicycle",
    "traffic_cone": "traffic_cone",
}
LETVIC_NAME: Mapping[str, str] = {v: k for k, v in NUSCENES_NAME.items()}

#: Our TP metric names in the devkit's spelling (attr_err is not reported: SPD has no attributes).
TP_METRICS: tuple[str, ...] = ("trans_err", "scale_err", "orient_err", "vel_err")


#: State of a forked worker process: set by :func:`_init_worker` from the parent's arguments.
_WORKER_STATE: tuple = ()


def _init_worker(*state) -> None:
    global _WORKER_STATE
    _WORKER_STATE = state


def _parallel_map(fn: Callable, items: list, workers: int, state: tuple) -> list:
    """``[fn(item) for item in items]`` with ``state`` available to ``fn`` as ``_WORKER_STATE``,
    in up to ``workers`` forked processes (the state is inherited, not pickled; only the small
    results come back). Serial when ``workers <= 1``, for one item, or where fork is unavailable."""
    global _WORKER_STATE
    if workers <= 1 or len(items) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        previous, _WORKER_STATE = _WORKER_STATE, state
        try:
            return [fn(item) for item in items]
        finally:
            _WORKER_STATE = previous
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(min(workers, len(items)), initializer=_init_worker, initargs=state) as pool:
        return pool.map(fn, items, chunksize=1)


@contextlib.contextmanager
def _lean_sklearn():
    """sklearn's own switches that skip its per-call input validation (the devkit calls
    ``euclidean_distances`` once per frame and threshold; validation is most of that time).
    The distances computed are unchanged."""
    with sklearn.config_context(assume_finite=True, skip_parameter_validation=True):
        yield


def nuscenes_name(class_name: str) -> str:
    """The nuScenes name our class is scored as.

    Raises:
        ConfigError: the class has no nuScenes counterpart.
    """
    try:
        name = NUSCENES_NAME[class_name]
    except KeyError:
        raise ConfigError(
            f"class {class_name!r} has no nuScenes name; known: {sorted(NUSCENES_NAME)}"
        ) from None
    assert name in DETECTION_NAMES
    return name


def _box_fields(sample: SampleBoxes, ego_translation: np.ndarray):
    """Per-box tuples (translation, size [w, l, h], rotation [w, x, y, z], velocity, ego_translation)."""
    b = sample.boxes
    translation = b.center.tolist()
    size = b.size[:, [1, 0, 2]].tolist()
    rotation = yaw_to_quaternion(b.yaw).tolist()
    velocity = b.velocity.tolist()
    ego = (b.center - np.asarray(ego_translation, dtype=np.float64).reshape(1, 3)).tolist()
    return zip(translation, size, rotation, velocity, ego)


def detection_eval_boxes(
    samples: Sequence[SampleBoxes], ego: Mapping[str, np.ndarray], is_gt: bool
) -> EvalBoxes:
    """Devkit ``EvalBoxes`` of ``DetectionBox`` for the given samples (every token present)."""
    eb = EvalBoxes()
    for sample in samples:
        boxes = []
        for (t, s, r, v, e), name, score in zip(
            _box_fields(sample, ego[sample.sample_token]), sample.class_name, sample.score
        ):
            boxes.append(
                DetectionBox(
                    sample_token=sample.sample_token, translation=tuple(t), size=tuple(s), rotation=tuple(r),
                    velocity=tuple(v), ego_translation=tuple(e), detection_name=nuscenes_name(name),
                    detection_score=-1.0 if is_gt else float(score), attribute_name="",
                )
            )
        eb.add_boxes(sample.sample_token, boxes)
    return eb


@dataclass
class DetectionWork:
    """Detection inputs in the devkit's containers, ready for the (class, threshold) accumulations."""

    gt_boxes: EvalBoxes
    pred_boxes: EvalBoxes
    classes: tuple[str, ...]
    protocol: EvalProtocol
    num_gt: dict[str, int]
    num_pred: dict[str, int]

    def jobs(self) -> list[tuple]:
        return [("detection", nuscenes_name(c), float(th)) for c in self.classes for th in self.protocol.dist_ths]

    def finish(self, mds: Mapping[tuple, DetectionMetricData]) -> dict[str, DetectionClassMetrics]:
        """AP per threshold (``calc_ap``) and TP errors at the TP threshold (``calc_tp``), per class."""
        p = self.protocol
        out: dict[str, DetectionClassMetrics] = {}
        for cls in self.classes:
            nu = nuscenes_name(cls)
            aps = {float(th): float(calc_ap(mds[("detection", nu, float(th))], p.min_recall, p.min_precision))
                   for th in p.dist_ths}
            md_tp = mds[("detection", nu, float(p.dist_th_tp))]
            not_applicable = p.tp_metrics_not_applicable.get(cls, ())
            tp = {m: (float("nan") if m in not_applicable else float(calc_tp(md_tp, p.min_recall, m)))
                  for m in TP_METRICS}
            out[cls] = DetectionClassMetrics(
                name=cls, ap_by_threshold=aps,
                ate=tp["trans_err"], ase=tp["scale_err"], aoe=tp["orient_err"], ave=tp["vel_err"],
                num_gt=self.num_gt[cls], num_pred=self.num_pred[cls],
            )
        return out


def prepare_detection(
    gt: Sequence[SampleBoxes],
    predictions: Mapping[str, SampleBoxes],
    ego: Mapping[str, np.ndarray],
    classes: Sequence[str],
    protocol: EvalProtocol,
) -> DetectionWork:
    """Devkit ``EvalBoxes`` of GT and predictions (every GT sample present, missing = no boxes).

    Args:
        gt: range-filtered GT of every evaluated sample (world frame).
        predictions: range-filtered predictions by sample token.
        ego: sample token -> (3,) ego origin in the world.
        classes: our class names to score.
        protocol: thresholds and TP rules.
    """
    tokens = [s.sample_token for s in gt]
    pred_list = [predictions.get(t) or SampleBoxes.empty(t) for t in tokens]
    return DetectionWork(
        gt_boxes=detection_eval_boxes(gt, ego, is_gt=True),
        pred_boxes=detection_eval_boxes(pred_list, ego, is_gt=False),
        classes=tuple(classes),
        protocol=protocol,
        num_gt={c: int(sum(int(np.sum(s.class_name == c)) for s in gt)) for c in classes},
        num_pred={c: int(sum(int(np.sum(s.class_name == c)) for s in pred_list)) for c in classes},
    )


def run_detection(
    gt: Sequence[SampleBoxes],
    predictions: Mapping[str, SampleBoxes],
    ego: Mapping[str, np.ndarray],
    classes: Sequence[str],
    protocol: EvalProtocol,
    workers: int = 1,
) -> dict[str, DetectionClassMetrics]:
    """Devkit detection metrics per class (see :func:`prepare_detection` for the arguments);
    ``workers`` processes share the (class, threshold) accumulations."""
    return run(prepare_detection(gt, predictions, ego, classes, protocol), None, workers)[0]


def tracking_config(protocol: EvalProtocol, classes: Sequence[str]) -> TrackingConfig:
    """A devkit ``TrackingConfig`` for our classes; building it sets the devkit's module globals
    (``TRACKING_NAMES``, ``TrackingMetricData.nelem``), so call it before any ``TrackingBox``."""
    names = [nuscenes_name(c) for c in classes]
    return TrackingConfig(
        tracking_names=names,
        pretty_tracking_names={n: n for n in names},
        tracking_colors={n: "C0" for n in names},
        class_range={nuscenes_name(c): float(protocol.class_range[c]) for c in classes},
        dist_fcn="center_distance",
        dist_th_tp=float(protocol.dist_th_tp),
        min_recall=float(protocol.tracking_min_recall),
        max_boxes_per_sample=protocol.max_boxes_per_sample,
        metric_worst=dict(protocol.tracking_metric_worst),
        num_thresholds=int(protocol.tracking_num_thresholds),
    )


def _tracking_boxes(sample: SampleBoxes, ego_translation: np.ndarray, is_gt: bool) -> list[TrackingBox]:
    out = []
    for (t, s, r, v, e), name, score, tid in zip(
        _box_fields(sample, ego_translation), sample.class_name, sample.score, sample.track_id
    ):
        out.append(
            TrackingBox(
                sample_token=sample.sample_token, translation=tuple(t), size=tuple(s), rotation=tuple(r),
                velocity=tuple(v), ego_translation=tuple(e), tracking_id=str(tid),
                tracking_name=nuscenes_name(name), tracking_score=-1.0 if is_gt else float(score),
            )
        )
    return out


def _timestamp_key(seconds: float) -> int:
    return int(round(seconds * 1e6))


def build_tracks(
    gt: Sequence[GroundTruthFrame], predictions: Mapping[str, SampleBoxes]
) -> tuple[dict, dict]:
    """The devkit loader's ``create_tracks`` for GT and predictions, without a nuScenes database.

    Returns:
        (tracks_gt, tracks_pred), each {sequence id: {timestamp (us): [TrackingBox]}} with every GT
        timestamp present, in time order; prediction scores replaced by their track's mean score
        (before interpolation, as the devkit does), then gaps interpolated in both.
    """
    tracks_gt: dict[str, dict[int, list]] = defaultdict(lambda: defaultdict(list))
    tracks_pred: dict[str, dict[int, list]] = defaultdict(lambda: defaultdict(list))
    frames = sorted(gt, key=lambda f: (f.sequence_id, f.timestamp))
    for f in frames:
        ts = _timestamp_key(f.timestamp)
        if ts in tracks_gt[f.sequence_id]:
            raise ValueError(f"sequence {f.sequence_id}: two frames share the timestamp {f.timestamp} s "
                             f"(frame {f.sample_token})")
        tracks_gt[f.sequence_id][ts] = _tracking_boxes(f.as_sample_boxes(), f.ego_translation, is_gt=True)
        pred = predictions.get(f.sample_token)
        tracks_pred[f.sequence_id][ts] = (
            [] if pred is None else _tracking_boxes(pred, f.ego_translation, is_gt=False)
        )
    # Track score = mean box score of the track within its scene (devkit create_tracks).
    for scene_tracks in tracks_pred.values():
        scores: dict[str, list[float]] = defaultdict(list)
        for boxes in scene_tracks.values():
            for box in boxes:
                scores[box.tracking_id].append(box.tracking_score)
        mean = {tid: float(np.mean(s)) for tid, s in scores.items()}
        for boxes in scene_tracks.values():
            for box in boxes:
                box.tracking_score = mean[box.tracking_id]
    for tracks in (tracks_gt, tracks_pred):
        for scene in list(tracks):
            tracks[scene] = interpolate_tracks(tracks[scene])
            tracks[scene] = defaultdict(list, sorted(tracks[scene].items(), key=lambda kv: kv[0]))
    return dict(tracks_gt), dict(tracks_pred)


def _class_metrics(metrics: NuTrackingMetrics, class_name: str) -> TrackingClassMetrics:
    values = {m: metrics.compute_metric(m, class_name) for m in TRACKING_METRIC_NAMES}
    return TrackingClassMetrics(**values)


class _CategoricalIdEvaluation(TrackingEvaluation):
    """The devkit's ``TrackingEvaluation``, with the GT id column (``OId``) of its merged event table
    stored as a pandas ``Categorical`` before the metrics are computed from it.

    Nothing else changes: the devkit's and motmetrics' metric functions run unmodified on the same
    events. Three of them (FRAG, TID, LGD) filter the whole table once per GT track
    (``df.noraw.OId == o``), quadratic in the split size; on a categorical column each comparison
    is one integer comparison per row instead of a Python string comparison. The values are
    identical (tested against the plain class).
    """

    def accumulate_threshold(self, threshold: float = None):
        events, scores = super().accumulate_threshold(threshold)
        if threshold is not None and len(events):
            events = events.assign(OId=events["OId"].astype("category"))
        return events, scores


def accumulate_tracking(tracks_gt, tracks_pred, cfg: TrackingConfig, nu_name: str,
                        evaluation_cls: type = _CategoricalIdEvaluation) -> TrackingMetricData:
    """``TrackingEvaluation.accumulate`` of one class, with sklearn's input validation off."""
    ev = evaluation_cls(
        tracks_gt, tracks_pred, nu_name, cfg.dist_fcn_callable, cfg.dist_th_tp, cfg.min_recall,
        num_thresholds=TrackingMetricData.nelem, metric_worst=cfg.metric_worst, verbose=False,
    )
    with _lean_sklearn():
        return ev.accumulate()


@dataclass
class TrackingWork:
    """Tracking inputs as the devkit's tracks, ready for the per-class accumulations.

    Building it (:func:`prepare_tracking`) sets the devkit's module globals through ``cfg``.
    """

    tracks_gt: dict
    tracks_pred: dict
    cfg: TrackingConfig
    classes: tuple[str, ...]
    num_gt: dict[str, int]

    def jobs(self) -> list[tuple]:
        """One job per class, biggest first (so that parallel workers finish together)."""
        order = sorted(self.classes, key=lambda c: -self.num_gt[c])
        return [("tracking", nuscenes_name(c)) for c in order]

    def finish(self, mds: Mapping[tuple, TrackingMetricData]) -> tuple[dict[str, TrackingClassMetrics], TrackingClassMetrics]:
        """The aggregation of ``TrackingEval.evaluate`` into the devkit's ``TrackingMetrics``: CLEAR
        metrics at the threshold of best MOTA; AMOTA / AMOTP over the recall thresholds, the worst
        value for unreached ones."""
        cfg = self.cfg
        metrics = NuTrackingMetrics(cfg)
        for cls in self.classes:
            nu = nuscenes_name(cls)
            md = mds[("tracking", nu)]
            best = None if np.all(np.isnan(md.mota)) else int(np.nanargmax(md.mota))
            if best is not None:
                for metric_name in MOT_METRIC_MAP.values():
                    if metric_name == "":
                        continue
                    metrics.add_label_metric(metric_name, nu, md.get_metric(metric_name)[best])
            for metric_name, source in AVG_METRIC_MAP.items():
                values = np.array(md.get_metric(source), dtype=float)
                if np.all(np.isnan(values)):
                    value = np.nan
                else:
                    values[np.isnan(values)] = cfg.metric_worst[metric_name]
                    value = float(np.nanmean(values))
                metrics.add_label_metric(metric_name, nu, value)
        per_class = {cls: _class_metrics(metrics, nuscenes_name(cls)) for cls in self.classes}
        return per_class, _class_metrics(metrics, "all")


def prepare_tracking(
    gt: Sequence[GroundTruthFrame],
    predictions: Mapping[str, SampleBoxes],
    classes: Sequence[str],
    protocol: EvalProtocol,
) -> TrackingWork:
    """A fresh ``TrackingConfig`` (it sets the devkit globals before any ``TrackingBox``), then the
    loader's tracks (:func:`build_tracks`).

    Args:
        gt: range-filtered GT frames of every evaluated sample.
        predictions: range-filtered tracking predictions by sample token (missing = no boxes).
        classes: our tracking class names.
        protocol: thresholds and worst values.
    """
    cfg = tracking_config(protocol, classes)
    tracks_gt, tracks_pred = build_tracks(gt, predictions)
    num_gt = {c: sum(int(np.sum(f.class_name == c)) for f in gt) for c in classes}
    return TrackingWork(tracks_gt, tracks_pred, cfg, tuple(classes), num_gt)


def run_tracking(
    gt: Sequence[GroundTruthFrame],
    predictions: Mapping[str, SampleBoxes],
    classes: Sequence[str],
    protocol: EvalProtocol,
    workers: int = 1,
) -> tuple[dict[str, TrackingClassMetrics], TrackingClassMetrics]:
    """Devkit tracking metrics per class and over classes (counts summed, the others averaged
    ignoring NaN: the devkit's ``TrackingMetrics.compute_metric(name, "all")``); see
    :func:`prepare_tracking` for the arguments. ``workers`` processes share the classes."""
    return run(None, prepare_tracking(gt, predictions, classes, protocol), workers)[1]


def _job(job: tuple):
    detection, tracking = _WORKER_STATE
    if job[0] == "detection":
        return accumulate(detection.gt_boxes, detection.pred_boxes, job[1], center_distance, job[2])
    md = accumulate_tracking(tracking.tracks_gt, tracking.tracks_pred, tracking.cfg, job[1])
    return md.serialize()  # crosses process boundaries as plain lists


def run(detection: DetectionWork | None, tracking: TrackingWork | None, workers: int = 1):
    """All accumulations of a detection and / or a tracking evaluation in one pool of ``workers``
    processes (tracking classes first, biggest first; the detection jobs fill the gaps).

    Returns:
        (detection per-class metrics or None, (tracking per-class, over-classes metrics) or None).
    """
    jobs = (tracking.jobs() if tracking else []) + (detection.jobs() if detection else [])
    outputs = dict(zip(jobs, _parallel_map(_job, jobs, workers, (detection, tracking))))
    det_out = trk_out = None
    if detection is not None:
        det_out = detection.finish({k: v for k, v in outputs.items() if k[0] == "detection"})
    if tracking is not None:
        mds = {k: TrackingMetricData.deserialize(v) for k, v in outputs.items() if k[0] == "tracking"}
        trk_out = tracking.finish(mds)
    return det_out, trk_out
