"""AB3DMOT (Weng et al. 2020), the tracking-by-detection baseline: Kalman filter + 3-D GIoU matching.

Modules: :mod:`letvic.data.objects` (``Detections``, ``TrackedObjects``, shared with LET-VIC), :mod:`.kalman` (the box filter),
:mod:`.iou3d` (vectorised rotated-box IoU / GIoU), :mod:`.association` (affinities, Hungarian and
greedy matching), :mod:`.tracker` (the tracker and its per-class parameters). See docs/baselines.md.
"""

from letvic.baselines.ab3dmot.association import AffinityMetric, Association, Matcher, affinity, associate
from letvic.baselines.ab3dmot.iou3d import PairwiseOverlap, giou_3d, iou_3d, pairwise_overlap
from letvic.baselines.ab3dmot.kalman import BoxKalmanFilter, KalmanNoise, orientation_correction
from letvic.data.objects import Detections, TrackedObjects
from letvic.baselines.ab3dmot.tracker import (
    AB3DMOT,
    AB3DMOTConfig,
    ClassTrackingParams,
    Track,
    TrackingFrame,
    track_sequence,
    v2x_seq_class_params,
)

__all__ = [
    "AB3DMOT",
    "AB3DMOTConfig",
    "AffinityMetric",
    "Association",
    "BoxKalmanFilter",
    "ClassTrackingParams",
    "Detections",
    "KalmanNoise",
    "Matcher",
    "PairwiseOverlap",
    "Track",
    "TrackedObjects",
    "TrackingFrame",
    "affinity",
    "associate",
    "giou_3d",
    "iou_3d",
    "orientation_correction",
    "pairwise_overlap",
    "track_sequence",
    "v2x_seq_class_params",
]
