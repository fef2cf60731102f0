"""Typed configuration of the PointPillars baseline: fusion mode, anchors, loss, post-processing, presets.

The pillar encoders and the 2-D trunk are LET-VIC's own (:class:`letvic.models.config.PillarConfig`,
:class:`letvic.models.config.TrunkConfig`); only the anchor head, its targets and its losses are
PointPillars' (Lang et al. 2019, the SECOND box encoding). Per-class anchor values are parallel
tuples in ``classes`` order, so every value can be set with ``--set`` (e.g.
``pointpillars.anchors.pos_iou=0.6,0.5,0.5,0.5``). Presets are plain functions.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

from letvic.errors import ConfigError
from letvic.models import config as letvic_presets
from letvic.models.config import INFRASTRUCTURE_RANGE, ModelConfig, PillarConfig, TrunkConfig


class FusionMode(enum.Enum):
    """How the infrastructure sweep is used.

    VEHICLE: vehicle points only. EARLY: infrastructure points moved into the vehicle LiDAR frame
    (``T_veh_from_inf``) and concatenated with the vehicle points. INTERMEDIATE: infrastructure BEV
    features warped into the vehicle feature grid and fused by a :class:`BEVFusionKind` module.
    LATE: each side detected separately (same trunk and head), infrastructure boxes moved into the
    vehicle frame and merged by score-aware NMS.
    """

    VEHICLE = "vehicle"
    EARLY = "early"
    INTERMEDIATE = "intermediate"
    LATE = "late"

    @classmethod
    def parse(cls, text: str) -> FusionMode:
        for m in cls:
            if text in (m.value, m.name):
                return m
        raise ConfigError(f"unknown fusion mode {text!r}; expected one of {[m.value for m in cls]}")


class BEVFusionKind(enum.Enum):
    """The intermediate-fusion module (the seam where V2VNet / FFNet plug in later).

    CONCAT: concatenate vehicle features, warped infrastructure features and the coverage mask, then a
    1x1 convolution (initialised to pass the vehicle features through). MAX: element-wise maximum
    where the infrastructure covers the cell.
    """

    CONCAT = "concat"
    MAX = "max"


@dataclass(frozen=True)
class AnchorConfig:
    """Anchors per class (parallel tuples, one entry per class in ``PointPillarsConfig.classes`` order).

    Attributes:
        lengths, widths, heights: anchor size (l, w, h) in metres.
        z_vehicle: anchor centre height in the vehicle LiDAR frame (metres; box centres, not bottoms).
        z_infrastructure: anchor centre height in the infrastructure virtual-LiDAR frame (late fusion).
        pos_iou: an anchor whose best rotated BEV IoU with a GT of its class is >= this is positive.
        neg_iou: an anchor whose best IoU is < this is negative (between the two: ignored).
        rotations: anchor headings in radians at every location (0 and 90 degrees).
    """

    lengths: tuple[float, ...] = (4.5, 0.6, 1.8, 0.4)
    widths: tuple[float, ...] = (1.9, 0.6, 0.7, 0.4)
    heights: tuple[float, ...] = (1.6, 1.75, 1.6, 0.7)
    z_vehicle: tuple[float, ...] = (-1.1, -1.0, -1.1, -1.55)
    z_infrastructure: tuple[float, ...] = (-1.2, -1.1, -1.2, -1.65)
    pos_iou: tuple[float, ...] = (0.6, 0.5, 0.5, 0.5)
    neg_iou: tuple[float, ...] = (0.45, 0.35, 0.35, 0.35)
    rotations: tuple[float, ...] = (0.0, math.pi / 2)

    def check(self, num_classes: int) -> None:
        """Raise ConfigError unless every per-class tuple has ``num_classes`` entries and values are sane."""
        for name in ("lengths", "widths", "heights", "z_vehicle", "z_infrastructure", "pos_iou", "neg_iou"):
            n = len(getattr(self, name))
            if n != num_classes:
                raise ConfigError(f"pointpillars.anchors.{name}: expected {num_classes} values (one per class), "
                                  f"got {n}")
        if min(self.lengths + self.widths + self.heights) <= 0:
            raise ConfigError("pointpillars.anchors: anchor sizes must be > 0 metres")
        for p, q in zip(self.pos_iou, self.neg_iou):
            if not 0 <= q <= p <= 1:
                raise ConfigError(f"pointpillars.anchors: need 0 <= neg_iou <= pos_iou <= 1, got neg {q}, pos {p}")
        if not self.rotations:
            raise ConfigError("pointpillars.anchors.rotations: expected at least one heading")

    @property
    def per_location(self) -> int:
        """Anchors per feature cell: classes x rotations."""
        return len(self.lengths) * len(self.rotations)


@dataclass(frozen=True)
class DetectionLossConfig:
    """PointPillars' losses (mmdet3d's values).

    Attributes:
        focal_alpha, focal_gamma: sigmoid focal loss of the anchor scores.
        cls_weight: weight of the classification loss.
        box_weight: weight of the smooth-L1 box loss (sin-difference on yaw).
        dir_weight: weight of the 2-bin direction cross-entropy.
        smooth_l1_beta: transition point of the smooth-L1 loss.
        code_weights: per-entry weights of the 7 residuals (dx, dy, dz, dl, dw, dh, dyaw).
        dir_offset: direction bins are [dir_offset, dir_offset + pi) and the other half (radians).
    """

    focal_alpha: float = 0.25
    focal_gamma: float = 2.0
    cls_weight: float = 1.0
    box_weight: float = 2.0
    dir_weight: float = 0.2
    smooth_l1_beta: float = 1.0 / 9.0
    code_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    dir_offset: float = math.pi / 4


@dataclass(frozen=True)
class PointPillarsConfig:
    """The whole PointPillars baseline.

    Attributes:
        classes: detected classes, in label-index order (anchor tuples follow it).
        vehicle_pillars, infrastructure_pillars: per-side pillarisation (own range, own weights);
            the infrastructure one is built for INTERMEDIATE and LATE fusion only.
        trunk: the shared 2-D trunk; the head reads its finest FPN level (stride ``stage_strides[0]``).
        anchors: anchor sizes, heights, IoU thresholds.
        loss: loss weights.
        fusion: how the infrastructure is used.
        bev_fusion: the intermediate-fusion module.
        nms_iou: rotated BEV IoU above which a lower-scoring box of the same class is suppressed.
        late_merge_iou: BEV IoU at which a vehicle box and an infrastructure box are merged (late fusion).
        score_threshold: boxes scoring below this are dropped before NMS.
        nms_pre: best-scoring anchors decoded per side before NMS.
        max_boxes: boxes kept per frame after NMS.
    """

    classes: tuple[str, ...] = ("car", "pedestrian", "bicycle", "traffic_cone")
    vehicle_pillars: PillarConfig = field(default_factory=PillarConfig)
    infrastructure_pillars: PillarConfig = field(
        default_factory=lambda: PillarConfig(point_cloud_range=INFRASTRUCTURE_RANGE)
    )
    trunk: TrunkConfig = field(default_factory=TrunkConfig)
    anchors: AnchorConfig = field(default_factory=AnchorConfig)
    loss: DetectionLossConfig = field(default_factory=DetectionLossConfig)
    fusion: FusionMode = FusionMode.VEHICLE
    bev_fusion: BEVFusionKind = BEVFusionKind.CONCAT
    nms_iou: float = 0.1
    late_merge_iou: float = 0.1
    score_threshold: float = 0.05
    nms_pre: int = 500
    max_boxes: int = 300

    def __post_init__(self) -> None:
        if not isinstance(self.fusion, FusionMode):
            raise ConfigError(f"pointpillars.fusion must be one of {[m.value for m in FusionMode]}, "
                              f"got {self.fusion!r}")
        self.anchors.check(len(self.classes))
        if len(self.loss.code_weights) != 7:
            raise ConfigError(f"pointpillars.loss.code_weights: expected 7 values, got {len(self.loss.code_weights)}")
        if self.uses_infrastructure_encoder and (
                self.vehicle_pillars.out_channels != self.infrastructure_pillars.out_channels):
            raise ConfigError("pointpillars: both sides' pillar nets must have the same out_channels "
                              "(one shared trunk)")
        for name in ("nms_iou", "late_merge_iou"):
            if not 0 < getattr(self, name) <= 1:
                raise ConfigError(f"pointpillars.{name} must be in (0, 1], got {getattr(self, name)}")
        if self.nms_pre < 1 or self.max_boxes < 1:
            raise ConfigError(f"pointpillars.nms_pre and max_boxes must be >= 1, got {self.nms_pre}, {self.max_boxes}")

    @property
    def num_classes(self) -> int:
        return len(self.classes)

    @property
    def uses_infrastructure_encoder(self) -> bool:
        """Whether an infrastructure pillar encoder is built (INTERMEDIATE and LATE fusion)."""
        return self.fusion in (FusionMode.INTERMEDIATE, FusionMode.LATE)

    @property
    def head_stride(self) -> int:
        """Canvas cells per head cell: the stride of the finest FPN level."""
        return int(self.trunk.stage_strides[0])


def _from_letvic(model: ModelConfig, fusion: FusionMode) -> PointPillarsConfig:
    """LET-VIC's pillar encoders and trunk of a model preset, without the extra stride-2 FPN levels (the
    head reads only the finest level, so they would be dead weight)."""
    return PointPillarsConfig(
        classes=model.classes,
        vehicle_pillars=model.vehicle_pillars,
        infrastructure_pillars=model.infrastructure_pillars,
        trunk=replace(model.trunk, extra_levels=0),
        fusion=fusion,
    )


def small(fusion: FusionMode = FusionMode.VEHICLE) -> PointPillarsConfig:
    """LET-VIC's ``small`` pillars and trunk (0.8 m pillars, the same SECOND stages and FPN width), so the
    baseline and the model share their feature extractor's size; head grid 64 x 64 cells of 1.6 m."""
    return _from_letvic(letvic_presets.small(), fusion)


def tiny(fusion: FusionMode = FusionMode.VEHICLE) -> PointPillarsConfig:
    """LET-VIC's ``tiny`` pillars and trunk, for tests: 1.6 m pillars, head grid 32 x 32 cells of 3.2 m."""
    return _from_letvic(letvic_presets.tiny(), fusion)


PRESETS = {"small": small, "tiny": tiny}


def preset(name: str, fusion: FusionMode | str = FusionMode.VEHICLE) -> PointPillarsConfig:
    """The named preset with the given fusion mode; ConfigError naming the valid presets on a typo."""
    mode = fusion if isinstance(fusion, FusionMode) else FusionMode.parse(fusion)
    try:
        make = PRESETS[name]
    except KeyError:
        raise ConfigError(f"unknown PointPillars preset {name!r}; expected one of {sorted(PRESETS)}") from None
    return make(mode)
