"""nuScenes-protocol evaluation of detection and tracking results on V2X-Seq-SPD.

protocol.py (the named protocol constant), results.py (predictions, results files), ground_truth.py
(world-frame GT from cooperative frames), filtering.py (class ranges), metrics.py (typed metrics,
``evaluate_detection`` / ``evaluate_tracking``), devkit.py (the only module importing nuscenes).
Importing this package does not import the devkit.
"""

from letvic.eval.ground_truth import GroundTruth, GroundTruthFrame, build_ground_truth, ground_truth_from_spd
from letvic.eval.metrics import (
    DetectionClassMetrics,
    DetectionMetrics,
    TrackingClassMetrics,
    TrackingMetrics,
    evaluate,
    evaluate_detection,
    evaluate_tracking,
)
from letvic.eval.protocol import SPD_NUSCENES_V1, EvalProtocol
from letvic.eval.results import (
    FramePredictions,
    ResultKind,
    Results,
    SampleBoxes,
    read_results,
    results_from_predictions,
    write_results,
)

__all__ = [
    "SPD_NUSCENES_V1", "EvalProtocol", "FramePredictions", "ResultKind", "Results", "SampleBoxes",
    "read_results", "results_from_predictions", "write_results", "GroundTruth", "GroundTruthFrame",
    "build_ground_truth", "ground_truth_from_spd", "DetectionClassMetrics", "DetectionMetrics",
    "TrackingClassMetrics", "TrackingMetrics", "evaluate", "evaluate_detection", "evaluate_tracking",
]
