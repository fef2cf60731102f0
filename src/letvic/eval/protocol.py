"""The evaluation protocol: one named, versioned constant, never user configuration.

``SPD_NUSCENES_V1`` is the protocol of the LET-VIC paper family (REFERENCE section 5): the
nuscenes-devkit detection ("detection_cvpr_2019") and tracking ("tracking_nips_2019") settings,
applied to V2X-Seq-SPD's cooperative labels in the world frame, with per-class ranges measured in
the ground plane from the ego vehicle's NovAtel origin. A change of any value is a new protocol
(a new constant with a new version), so that numbers computed under different settings can never be
mistaken for one another: every metrics file records ``protocol.name``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping


def _frozen(d: dict) -> Mapping:
    return MappingProxyType(dict(d))


@dataclass(frozen=True)
class EvalProtocol:
    """All settings of one evaluation protocol.

    Attributes:
        name: the protocol's identifier, written into every metrics file ("spd-nuscenes-v1").
        detection_classes: classes scored by detection (their nuScenes names are the same strings).
        tracking_classes: classes scored by tracking (a subset of ``detection_classes``).
        class_range: class -> maximum ground-plane distance in metres from the ego origin; a GT or
            predicted box is kept only when its distance is strictly below it (the devkit's rule).
        dist_ths: detection matching thresholds, centre distance in the ground plane (metres).
        dist_th_tp: the threshold at which the TP errors (ATE, ASE, AOE, AVE) are computed (metres);
            also the tracking match threshold.
        min_recall, min_precision: detection AP clips recall and precision below these.
        max_boxes_per_sample: a results file may hold at most this many boxes per sample.
        tracking_min_recall: the lowest recall threshold of AMOTA / AMOTP.
        tracking_num_thresholds: number of recall thresholds of AMOTA / AMOTP.
        tracking_metric_worst: the devkit's fall-back value of each tracking metric when a recall
            threshold is not reached (-1: derived from the GT counts by the devkit).
        tp_metrics_not_applicable: class -> TP metrics reported as NaN for it (the devkit's rule:
            a traffic cone has no orientation, velocity or attribute).
    """

    name: str
    detection_classes: tuple[str, ...]
    tracking_classes: tuple[str, ...]
    class_range: Mapping[str, float]
    dist_ths: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)
    dist_th_tp: float = 2.0
    min_recall: float = 0.1
    min_precision: float = 0.1
    max_boxes_per_sample: int = 500
    tracking_min_recall: float = 0.1
    tracking_num_thresholds: int = 40
    tracking_metric_worst: Mapping[str, float] = field(default_factory=lambda: _frozen({}))
    tp_metrics_not_applicable: Mapping[str, tuple[str, ...]] = field(default_factory=lambda: _frozen({}))

    def __post_init__(self) -> None:
        missing = [c for c in self.detection_classes if c not in self.class_range]
        if missing:
            raise ValueError(f"protocol {self.name}: no class_range for {missing}")
        extra = [c for c in self.tracking_classes if c not in self.detection_classes]
        if extra:
            raise ValueError(f"protocol {self.name}: tracking classes {extra} are not detection classes")
        if self.dist_th_tp not in self.dist_ths:
            raise ValueError(f"protocol {self.name}: dist_th_tp {self.dist_th_tp} is not one of {self.dist_ths}")

    def classes(self, kind: str) -> tuple[str, ...]:
        """The classes of ``kind`` ("detection" or "tracking")."""
        if kind == "detection":
            return self.detection_classes
        if kind == "tracking":
            return self.tracking_classes
        raise ValueError(f"unknown kind {kind!r}; expected 'detection' or 'tracking'")

    def to_json(self) -> dict:
        """A JSON-ready description of the protocol (written next to the metrics)."""
        return {
            "name": self.name,
            "detection_classes": list(self.detection_classes),
            "tracking_classes": list(self.tracking_classes),
            "class_range": dict(self.class_range),
            "dist_ths": list(self.dist_ths),
            "dist_th_tp": self.dist_th_tp,
            "min_recall": self.min_recall,
            "min_precision": self.min_precision,
            "max_boxes_per_sample": self.max_boxes_per_sample,
            "tracking_min_recall": self.tracking_min_recall,
            "tracking_num_thresholds": self.tracking_num_thresholds,
            "tracking_metric_worst": dict(self.tracking_metric_worst),
            "tp_metrics_not_applicable": {k: list(v) for k, v in self.tp_metrics_not_applicable.items()},
        }


#: The paper family's protocol: nuScenes detection_cvpr_2019 + tracking_nips_2019 values,
#: V2X-Seq-SPD cooperative labels in the world frame, ranges from the ego NovAtel origin.
SPD_NUSCENES_V1 = EvalProtocol(
    name="spd-nuscenes-v1",
    detection_classes=("car", "pedestrian", "bicycle", "traffic_cone"),
    tracking_classes=("car", "pedestrian", "bicycle"),
    class_range=_frozen({"car": 50.0, "pedestrian": 40.0, "bicycle": 40.0, "traffic_cone": 30.0}),
    dist_ths=(0.5, 1.0, 2.0, 4.0),
    dist_th_tp=2.0,
    min_recall=0.1,
    min_precision=0.1,
    max_boxes_per_sample=500,
    tracking_min_recall=0.1,
    tracking_num_thresholds=40,
    # tracking_nips_2019's metric_worst, verbatim.
    tracking_metric_worst=_frozen({
        "amota": 0.0, "amotp": 2.0, "recall": 0.0, "motar": 0.0, "mota": 0.0, "motp": 2.0, "mt": 0.0,
        "ml": -1.0, "faf": 500, "gt": -1, "tp": 0.0, "fp": -1.0, "fn": -1.0, "ids": -1.0, "frag": -1.0,
        "tid": 20, "lgd": 20,
    }),
    tp_metrics_not_applicable=_frozen({"traffic_cone": ("orient_err", "vel_err", "attr_err")}),
)

#: Protocols by name (for reading the name back from a metrics file).
PROTOCOLS: Mapping[str, EvalProtocol] = _frozen({SPD_NUSCENES_V1.name: SPD_NUSCENES_V1})
