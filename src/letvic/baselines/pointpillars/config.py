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
        check_pointpillars_ranges(self)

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


def _numbers(value) -> tuple:
    return value if isinstance(value, tuple) else (value,)


def _require(key: str, value, ok, what: str, integer: bool = False) -> None:
    """ConfigError naming ``key`` unless every entry of ``value`` is a (finite) number for which ``ok`` holds."""
    values = _numbers(value)
    kinds = (int,) if integer else (int, float)
    if not values or not all(isinstance(v, kinds) and not isinstance(v, bool) and math.isfinite(v) and ok(v)
                             for v in values):
        raise ConfigError(f"{key}: expected {what}, got {list(value) if isinstance(value, tuple) else value!r}")


def _check_pillars(key: str, p: PillarConfig) -> None:
    rng = p.point_cloud_range
    _require(f"{key}.point_cloud_range", rng, lambda v: True, "6 finite numbers")
    if len(rng) != 6 or any(hi <= lo for lo, hi in zip(rng[:3], rng[3:])):
        raise ConfigError(f"{key}.point_cloud_range: expected (x_min, y_min, z_min, x_max, y_max, z_max) with each "
                          f"max above its min, got {list(rng)}")
    _require(f"{key}.pillar_size", p.pillar_size, lambda v: v > 0, "sizes > 0 (metres)")
    if len(p.pillar_size) != 2:
        raise ConfigError(f"{key}.pillar_size: expected (x, y) metres, got {list(p.pillar_size)}")
    for name in ("max_points_per_pillar", "max_pillars_train", "max_pillars_test", "in_features", "out_channels"):
        _require(f"{key}.{name}", getattr(p, name), lambda v: v >= 1, "an integer >= 1", integer=True)
    if p.in_features < 4:
        raise ConfigError(f"{key}.in_features: expected >= 4 (x, y, z, intensity), got {p.in_features}")
    _require(f"{key}.bn_momentum", p.bn_momentum, lambda v: 0 <= v <= 1, "a value in [0, 1]")


def _check_grid(key: str, p: PillarConfig, stride: int) -> None:
    """The head grid is the pillar canvas at ``stride`` x the pillar size: each extent of the range must be a
    whole number of head cells (the detector's features would otherwise not match its anchors)."""
    rng = p.point_cloud_range
    for axis, extent, cell in (("x", rng[3] - rng[0], p.pillar_size[0]), ("y", rng[4] - rng[1], p.pillar_size[1])):
        cells = extent / (cell * stride)
        if round(cells) < 1 or abs(cells - round(cells)) > 1e-6 * max(1.0, cells):
            raise ConfigError(f"{key}: the {axis} extent of point_cloud_range ({extent:g} m) must be a whole multiple "
                              f"of pillar_size x trunk.stage_strides[0] = {cell * stride:g} m (got {cells:g} head cells)")


def check_pointpillars_ranges(cfg: PointPillarsConfig) -> None:
    """Refuse values outside their meaning, naming the key as ``pointpillars.SECTION.FIELD`` (what
    :func:`letvic.models.config.check_model_ranges` does for LET-VIC): every number finite; integer sizes
    and counts >= 1 (``trunk.extra_levels`` >= 0); pillar sizes > 0; batch-norm momenta and
    ``loss.focal_alpha`` in [0, 1]; ``score_threshold`` in [0, 1]; loss weights, ``focal_gamma``,
    ``smooth_l1_beta`` and ``code_weights`` >= 0; each ``point_cloud_range`` with its maxima above its
    minima and extents that are whole multiples of ``pillar_size x trunk.stage_strides[0]`` (the head grid).
    Run by :class:`PointPillarsConfig` itself, so a preset with ``--set``, a training configuration and a
    checkpoint's ``pointpillars`` metadata are all checked. Raises ConfigError."""
    sides = [("pointpillars.vehicle_pillars", cfg.vehicle_pillars)]
    if cfg.uses_infrastructure_encoder:
        sides.append(("pointpillars.infrastructure_pillars", cfg.infrastructure_pillars))
    for key, pillars in sides:
        _check_pillars(key, pillars)
    t = cfg.trunk
    for name in ("stage_channels", "stage_strides", "stage_layers"):
        _require(f"pointpillars.trunk.{name}", getattr(t, name), lambda v: v >= 1, "integers >= 1", integer=True)
    if not len(t.stage_channels) == len(t.stage_strides) == len(t.stage_layers):
        raise ConfigError(f"pointpillars.trunk: stage_channels, stage_strides and stage_layers need one entry per "
                          f"stage, got {len(t.stage_channels)}, {len(t.stage_strides)}, {len(t.stage_layers)}")
    _require("pointpillars.trunk.fpn_channels", t.fpn_channels, lambda v: v >= 1, "an integer >= 1", integer=True)
    _require("pointpillars.trunk.extra_levels", t.extra_levels, lambda v: v >= 0, "an integer >= 0", integer=True)
    _require("pointpillars.trunk.bn_momentum", t.bn_momentum, lambda v: 0 <= v <= 1, "a value in [0, 1]")
    for key, pillars in sides:
        _check_grid(key, pillars, cfg.head_stride)
    a = cfg.anchors
    for name in ("z_vehicle", "z_infrastructure", "rotations"):
        _require(f"pointpillars.anchors.{name}", getattr(a, name), lambda v: True, "finite numbers")
    for name in ("lengths", "widths", "heights"):
        _require(f"pointpillars.anchors.{name}", getattr(a, name), lambda v: v > 0, "sizes > 0 (metres)")
    loss = cfg.loss
    _require("pointpillars.loss.focal_alpha", loss.focal_alpha, lambda v: 0 <= v <= 1, "a value in [0, 1]")
    for name in ("focal_gamma", "cls_weight", "box_weight", "dir_weight", "smooth_l1_beta", "code_weights"):
        _require(f"pointpillars.loss.{name}", getattr(loss, name), lambda v: v >= 0, "values >= 0")
    _require("pointpillars.loss.dir_offset", loss.dir_offset, lambda v: True, "a finite number (radians)")
    _require("pointpillars.score_threshold", cfg.score_threshold, lambda v: 0 <= v <= 1, "a value in [0, 1]")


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
