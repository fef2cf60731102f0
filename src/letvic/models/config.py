"""Typed model configuration and the named presets (``paper``, ``small``, ``tiny``).

Defaults are the released LET-VIC values (REFERENCE section 2); derived values (grid shapes, level
count) are properties, never repeated by hand. Presets are plain functions returning a
:class:`ModelConfig`; ``preset(name)`` picks one and names the valid choices on a typo.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, fields, is_dataclass, replace

from letvic.errors import ConfigError
from letvic.geometry.bev_grid import BEVGrid
from letvic.models.codec_config import MessageConfig

VEHICLE_RANGE = (-51.2, -51.2, -5.0, 51.2, 51.2, 3.0)
INFRASTRUCTURE_RANGE = (0.0, -51.2, -5.0, 102.4, 51.2, 3.0)


class CECMode(enum.Enum):
    """Calibration Error Compensation (paper Eq. 6-9): learnable metric offsets of reference points.

    NONE: no compensation. GLOBAL: one (dx, dy) per side (as released, but zero-initialised).
    PER_QUERY: one (dx, dy) per BEV cell and side (as Eq. 6-7 index it). PREDICTED: a small head
    predicts each query's (dx, dy) per side from the query and the features it samples
    (zero-initialised output layer).
    """

    NONE = "none"
    GLOBAL = "global"
    PER_QUERY = "per_query"
    PREDICTED = "predicted"


class QueryInit(enum.Enum):
    """Where the decoder's detect queries come from.

    LEARNED: a learned embedding table (content, position) and a Linear for the reference points -
    the paper's / UniAD's design. BEV_HEATMAP: the top local maxima of a BEV centre heatmap
    (TransFusion-style, :mod:`letvic.models.heatmap`), with an auxiliary heatmap loss and an anchor-like
    matching; the ``small`` preset's choice (docs/model.md "Trainability" says what was measured).
    """

    LEARNED = "learned"
    BEV_HEATMAP = "bev_heatmap"


class CenterRefinement(enum.Enum):
    """How each decoder layer moves a query's reference centre (x, y) by its box head's centre entries.

    INVERSE_SIGMOID: added in inverse-sigmoid space over the whole BEV range (the release,
    Deformable DETR); near the range's middle one unit of the head's output is a quarter of the range
    (25.6 m for a 102.4 m range). CELLS: x, y entries are offsets in BEV cells, added linearly
    (CenterPoint / TransFusion's sub-cell regression: one unit is one cell). z always refines in
    inverse-sigmoid space.
    """

    INVERSE_SIGMOID = "inverse_sigmoid"
    CELLS = "cells"


@dataclass(frozen=True)
class PillarConfig:
    """Pillarisation and the pillar feature net of one side.

    Attributes:
        point_cloud_range: [x_min, y_min, z_min, x_max, y_max, z_max] metres in that side's LiDAR frame.
        pillar_size: (x, y) metres; the pillar height is the full z range.
        max_points_per_pillar: points kept per pillar (random subset beyond it).
        max_pillars_train, max_pillars_test: pillars kept per sweep.
        in_features: per-point input features (x, y, z, intensity).
        out_channels: pillar feature width (the scatter canvas channels).
        legacy_decoration: reproduce mmdet3d's legacy decoration, which overwrites absolute x, y
            with the pillar-centre offsets (off by default: a quirk, not a design).
        bn_momentum: BatchNorm1d momentum of the pillar net (released: 0.01; with it the running
            statistics lag ~100 steps behind the weights, which short CPU runs cannot afford).
    """

    point_cloud_range: tuple[float, float, float, float, float, float] = VEHICLE_RANGE
    pillar_size: tuple[float, float] = (0.2, 0.2)
    max_points_per_pillar: int = 100
    max_pillars_train: int = 16000
    max_pillars_test: int = 40000
    in_features: int = 4
    out_channels: int = 64
    legacy_decoration: bool = False
    bn_momentum: float = 0.01

    @property
    def grid(self) -> BEVGrid:
        """The pillar canvas (rows = y, cols = x)."""
        return BEVGrid.from_range(self.point_cloud_range, self.pillar_size)


@dataclass(frozen=True)
class TrunkConfig:
    """Shared 2-D trunk: SECOND backbone + FPN neck with extra stride-2 levels (one set of weights).

    ``bn_momentum``: BatchNorm2d momentum (released: 0.01; see :class:`PillarConfig`).
    """

    stage_channels: tuple[int, ...] = (64, 128, 256)
    stage_strides: tuple[int, ...] = (2, 2, 2)
    stage_layers: tuple[int, ...] = (3, 5, 5)
    fpn_channels: int = 256
    extra_levels: int = 1
    bn_momentum: float = 0.01

    @property
    def num_levels(self) -> int:
        return len(self.stage_channels) + self.extra_levels


@dataclass(frozen=True)
class BEVEncoderConfig:
    """Cooperative BEV encoder (Temporal Self-Attention -> VIC Cross-Attention -> FFN, post-norm).

    Attributes:
        bev_range: metric range of the BEV queries in the vehicle LiDAR frame.
        bev_shape: (rows, cols) of BEV queries; the cell size is derived.
        embed_dims: channel width C of BEV queries and of the FPN levels it reads.
        num_layers, num_heads, ffn_dims, dropout: transformer sizes.
        tsa_points: sampling points per head in temporal self-attention (1 level, queue of 2).
        cross_points: sampling points per head and level in VIC cross-attention, split evenly over the
            height anchors (BEVFormer's convention: 8 points / 4 anchors; must be a multiple of them).
        height_anchors: reference heights per BEV query, evenly between z_min and z_max of bev_range.
        cec: calibration error compensation mode.
        query_chunk: BEV queries per chunk in the memory-bounded deformable attention.
        side_gate: VIC cross-attention weighs the sides a query sees per head by a softmax over
            ``Linear(query + pos)`` (zero-initialised: the released mean of the sides to start with) instead
            of the fixed mean - so a query can lean on the side that sees its object.
        content_gate: the same softmax over sides, its logits from what each side sampled for the query
            (``Linear(sample) + per-side bias``, zero-initialised) - so a query can lean away from a side whose
            sample holds nothing of its object. Excludes ``side_gate``.
        side_scale: the cross-attention combines the vehicle's sample v and the infrastructure's i as
            ``v + m x (a * i - b * v)`` (m: the roadside sees the query; a, b learnt per channel, both from 0.5:
            the released mean to start with) instead of the mean - unlike the gates' convex weights it can reach
            the sum, which leaves the vehicle's evidence undiluted where the roadside adds nothing. Excludes
            both gates.
        use_prev_bev_at_inference: carry the previous BEV at inference (the release does not; False
            only to reproduce it).
    """

    bev_range: tuple[float, float, float, float, float, float] = VEHICLE_RANGE
    bev_shape: tuple[int, int] = (200, 200)
    embed_dims: int = 256
    num_layers: int = 6
    num_heads: int = 8
    ffn_dims: int = 512
    dropout: float = 0.1
    tsa_points: int = 4
    cross_points: int = 8
    height_anchors: int = 4
    cec: CECMode = CECMode.GLOBAL
    query_chunk: int = 10000
    side_gate: bool = False
    content_gate: bool = False
    side_scale: bool = False
    use_prev_bev_at_inference: bool = True

    @property
    def grid(self) -> BEVGrid:
        rows, cols = self.bev_shape
        r = self.bev_range
        return BEVGrid.from_range(r, ((r[3] - r[0]) / cols, (r[4] - r[1]) / rows))


@dataclass(frozen=True)
class DecoderConfig:
    """Track-query decoder (self-attention + deformable cross-attention into the BEV + FFN).

    Attributes:
        query_init: how the ``num_queries`` detect queries are made (:class:`QueryInit`).
        refinement: how each layer moves the reference centre (:class:`CenterRefinement`).
        heatmap_offset: with BEV-heatmap queries, the heatmap also regresses each cell's sub-cell
            centre offset (in cells, densely supervised at the GT cells) and a query starts at its cell
            centre + that offset instead of the cell centre.
        heatmap_score: with BEV-heatmap queries, a detect query's class probabilities are multiplied by
            its cell's heatmap probabilities (TransFusion's final score; inference and ranking only).
        fine_bev: the heatmap and the decoder read the cooperative BEV upsampled to the vehicle side's
            finest FPN level plus a projection of that level (:mod:`letvic.models.fine_bev`) instead of
            the BEV itself; needs the vehicle pillar range to equal the BEV range in x, y.
        fine_bev_infrastructure: with ``fine_bev`` and the infrastructure present, the fine map also adds a
            zero-initialised projection of the infrastructure's finest FPN level, sampled at the fine map's
            cell centres through ``T_inf_from_veh`` (zero outside its range), scaled per channel by
            ``1 + Linear(t_vehicle - t_inf)`` (zero-initialised: a late map can be discounted) - the
            roadside's finer geometry, which otherwise reaches the decoder only through the coarse BEV.
        num_queries ... memory_bank_len: transformer sizes and the track memory bank.
    """

    query_init: QueryInit = QueryInit.LEARNED
    refinement: CenterRefinement = CenterRefinement.INVERSE_SIGMOID
    heatmap_offset: bool = False
    heatmap_score: bool = False
    fine_bev: bool = False
    fine_bev_infrastructure: bool = False
    num_queries: int = 900
    num_layers: int = 6
    num_heads: int = 8
    ffn_dims: int = 512
    num_points: int = 4
    dropout: float = 0.1
    memory_bank: bool = False
    memory_bank_len: int = 4


@dataclass(frozen=True)
class TrackingConfig:
    """Track-query lifecycle at inference and query interaction in training (released values).

    ``duplicate_radius``: centre-distance de-duplication of live tracks and births at inference, as a
    fraction of the box's sqrt(l x w) (0: off, as released; :mod:`letvic.models.duplicates`), but at least
    ``duplicate_min_m`` metres (0: no floor, as before); the detection results file uses the same rule.

    ``refresh_radius``: at inference a live track takes the box (and next reference) of the nearest
    detect query of its class that scores >= ``miss_score`` within this fraction of the track box's
    sqrt(l x w), but at least ``refresh_min_m`` metres (small objects drift further than their size);
    that detect query is then not born (0: off, as released; :mod:`letvic.models.lifecycle`). With
    ``refresh_score`` a refreshed track's score becomes the larger of its own and the detect query's;
    with ``refresh_class`` the refresh ignores the track's class and the track reports the detection's.
    ``refresh_min_score`` > 0 replaces ``miss_score`` as the score a detect query needs to refresh a track
    (0: ``miss_score``, as before): with ``birth_score`` below ``miss_score`` a detection scoring between the
    two would otherwise be born as a new identity on top of the track it cannot refresh.

    ``velocity_gain``: at inference a carried track's velocity moves toward its measured one - this
    frame's box centre minus last frame's (moved by the ego motion), over the time between them - by this
    fraction each frame (an alpha filter; 0: off, the velocity head's output, as released). The estimate
    is what the track reports and what advances its reference into the next frame.

    ``refresh_from_motion``: the refresh gate is centred on the track's previous box moved by the ego motion
    and advanced by its velocity x dt (a constant-velocity prediction, as tracking-by-detection's) instead of
    the box its query decodes this frame (False, as before): a track query that jumps to a neighbour then
    still takes its own object's detection.

    ``coasting_report_score``: at inference a live track that no detect query refreshed this frame is
    reported only when its own score is >= this (0: off, ``report_score`` alone decides, as released).

    ``class_vote_decay``: at inference a track reports the class of its accumulated class evidence - each
    frame ``votes <- class_vote_decay x votes + p``, p the class probabilities of the box it reports (its
    refreshing detection's, or its own query's) - instead of this frame's argmax (0: off, this frame's
    class, as released; in [0, 1)). A rider read as a bicycle, then a car, then a traffic cone keeps one
    class, so its track is not cut into pieces by the per-class evaluation.

    ``detection_classes``: the detection results file lists each query's box under its reported class and
    also under its next ``detection_classes - 1`` most probable classes, each scored by its probability (1:
    its reported class only, as released; :meth:`letvic.models.letvic.StepOutput.detections`). The tracks
    are unchanged; a box whose class is uncertain (a rider between bicycle and car, a traffic cone between
    cone and pedestrian) still counts for its true class in the detection metrics, at its lower score.

    ``track_classes``: the tracking results file lists each reported track under its ``track_classes`` most
    likely classes (by its class votes, else this frame's probabilities), its reported class at its score and
    each other class at ``score x v_class / v_reported``, with the id ``track_id x K + class index`` (1: its
    reported class and its own id, as released; :meth:`letvic.models.letvic.StepOutput.tracked_objects`).
    The per-class evaluation then sees each class hypothesis of a track as one unbroken track - as a
    tracking-by-detection tracker that tracks each class of a two-class detection file apart does - instead
    of a track cut at every flip of its reported class. The model's tracks themselves are unchanged.
    """

    birth_score: float = 0.4
    miss_score: float = 0.35
    max_misses: int = 5
    report_score: float = 0.35
    train_keep_iou: float = 0.5
    train_drop_prob: float = 0.1
    train_fp_ratio: float = 0.3
    duplicate_radius: float = 0.0
    duplicate_min_m: float = 0.0
    refresh_radius: float = 0.0
    refresh_min_m: float = 0.0
    refresh_score: bool = False
    refresh_class: bool = False
    refresh_min_score: float = 0.0
    refresh_from_motion: bool = False
    velocity_gain: float = 0.0
    coasting_report_score: float = 0.0
    class_vote_decay: float = 0.0
    detection_classes: int = 1
    track_classes: int = 1


@dataclass(frozen=True)
class LossConfig:
    """ClipMatcher loss: focal classification + weighted L1 on the 10-value box code, plus (with
    ``QueryInit.BEV_HEATMAP`` only) ``heatmap_weight`` x the Gaussian focal loss of the BEV centre heatmap,
    whose Gaussians have a radius of at least ``heatmap_min_radius`` BEV cells, and (with
    ``DecoderConfig.heatmap_offset``) ``heatmap_offset_weight`` x the L1 of the sub-cell offsets at the GT
    cells (in cells).

    ``match_iou_cost`` adds ``match_iou_cost x (-GIoU)`` to the Hungarian cost and ``iou_weight`` a
    ``iou_weight x (1 - GIoU)`` loss on matched queries (both 0: off, as released); the GIoU is the
    bird's-eye-view one of the predicted box laid along the GT's heading (:mod:`letvic.models.giou`).

    ``intermediate_tracked_positives``: in the decoder layers before the last, objects held by track
    queries are also targets of detect queries (CO-MOT; :mod:`letvic.models.criterion`; off as released).
    ``last_layer_tracked_positives``: the same in the last layer too, for the loss only (identities still
    come from the exclusive assignment): the detect queries keep detecting tracked objects, which the
    inference refresh (``TrackingConfig.refresh_radius``) relies on (off as released).
    """

    focal_gamma: float = 2.0
    focal_alpha: float = 0.25
    cls_weight: float = 2.0
    box_weight: float = 0.25
    code_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.2, 0.2)
    match_cls_cost: float = 2.0
    match_box_cost: float = 0.25
    heatmap_weight: float = 1.0
    heatmap_min_radius: float = 2.0
    heatmap_offset_weight: float = 1.0
    match_iou_cost: float = 0.0
    iou_weight: float = 0.0
    intermediate_tracked_positives: bool = False
    last_layer_tracked_positives: bool = False


@dataclass(frozen=True)
class ModelConfig:
    """The whole model. ``use_infrastructure=False`` is LET-V (the vehicle-only variant).

    Attributes:
        classes: detected classes, in label-index order.
        vehicle_pillars, infrastructure_pillars: per-side pillarisation (own ranges, own weights).
        trunk: the shared 2-D trunk.
        encoder: the cooperative BEV encoder.
        decoder: the track-query decoder.
        tracking: lifecycle thresholds.
        loss: criterion weights.
        message: the infrastructure message codec (:mod:`letvic.models.codec_config`; off by default).
        use_infrastructure: False gives LET-V: infrastructure features are never used (the same path
            as a frame without infrastructure).
    """

    classes: tuple[str, ...] = ("car", "pedestrian", "bicycle", "traffic_cone")
    vehicle_pillars: PillarConfig = field(default_factory=PillarConfig)
    infrastructure_pillars: PillarConfig = field(
        default_factory=lambda: PillarConfig(point_cloud_range=INFRASTRUCTURE_RANGE)
    )
    trunk: TrunkConfig = field(default_factory=TrunkConfig)
    encoder: BEVEncoderConfig = field(default_factory=BEVEncoderConfig)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    message: MessageConfig = field(default_factory=MessageConfig)
    use_infrastructure: bool = True

    def __post_init__(self) -> None:
        self.message.check(self.trunk.num_levels, self.trunk.fpn_channels)
        if self.trunk.fpn_channels != self.encoder.embed_dims:
            raise ConfigError(
                f"trunk.fpn_channels ({self.trunk.fpn_channels}) must equal encoder.embed_dims "
                f"({self.encoder.embed_dims})"
            )
        if (self.decoder.heatmap_offset or self.decoder.heatmap_score) and \
                self.decoder.query_init is not QueryInit.BEV_HEATMAP:
            raise ConfigError("decoder.heatmap_offset / decoder.heatmap_score need decoder.query_init=bev_heatmap")
        if self.decoder.fine_bev_infrastructure and not self.decoder.fine_bev:
            raise ConfigError("decoder.fine_bev_infrastructure needs decoder.fine_bev=true")
        if self.encoder.side_gate + self.encoder.content_gate + self.encoder.side_scale > 1:
            on = [k for k in ("side_gate", "content_gate", "side_scale") if getattr(self.encoder, k)]
            raise ConfigError(f"model.encoder: {', '.join(on)} exclude each other: set one")
        if self.decoder.fine_bev:
            veh, bev = self.vehicle_pillars.point_cloud_range, self.encoder.bev_range
            if (veh[0], veh[1], veh[3], veh[4]) != (bev[0], bev[1], bev[3], bev[4]):
                raise ConfigError(f"decoder.fine_bev needs vehicle_pillars.point_cloud_range {veh} to cover the "
                                  f"encoder's bev_range {bev} in x, y")

    @property
    def num_classes(self) -> int:
        return len(self.classes)

    def vehicle_only(self) -> ModelConfig:
        """The LET-V variant of this configuration."""
        return replace(self, use_infrastructure=False)


def paper() -> ModelConfig:
    """The released LET-VIC sizes (``let_vic_delay0_10hz.py``), with the released track memory bank (length 4)."""
    return ModelConfig(decoder=DecoderConfig(memory_bank=True))


def small() -> ModelConfig:
    """CPU-trainable preset (2 cores, <= 100 ms per frame); see docs/model.md for how it was chosen, and
    docs/training.md "Recipe A/Bs" for its fine map, sub-cell offsets, cell-unit refinement, CO-MOT
    positives and track refresh (round 7: the refresh gate, score and class rules, birth 0.3, report 0.25)."""
    pillar = dict(pillar_size=(0.8, 0.8), max_points_per_pillar=32, max_pillars_train=6000, max_pillars_test=8000,
                  out_channels=32, bn_momentum=0.1)
    return ModelConfig(
        vehicle_pillars=PillarConfig(point_cloud_range=VEHICLE_RANGE, **pillar),
        infrastructure_pillars=PillarConfig(point_cloud_range=INFRASTRUCTURE_RANGE, **pillar),
        trunk=TrunkConfig(stage_channels=(32, 64, 128), stage_layers=(1, 2, 2), fpn_channels=64, extra_levels=1,
                          bn_momentum=0.1),
        # the two sides' mean, as released: the staged recipe with and without encoder.side_scale at equal frames
        # (docs/training.md "Session 23")
        encoder=BEVEncoderConfig(bev_shape=(40, 40), embed_dims=64, num_layers=2, num_heads=4, ffn_dims=128,
                                 tsa_points=4, cross_points=4, height_anchors=2),
        # the localisation options of issue 17's A/Bs (docs/training.md "Recipe A/Bs", rounds 3-4)
        decoder=DecoderConfig(query_init=QueryInit.BEV_HEATMAP, num_queries=150, num_layers=3, num_heads=4,
                              ffn_dims=128, fine_bev=True, heatmap_offset=True, refinement=CenterRefinement.CELLS),
        # the tracking stage's label assignment (docs/training.md "Round 10")
        loss=LossConfig(intermediate_tracked_positives=True, last_layer_tracked_positives=True),
        # the lifecycle both trained small models chose on train (docs/training.md "Round 7", "Round 8",
        # "Round 10", "Round 11", "Session 14", "Session 15", "Session 16", "Session 22", "Session 23"; LET-VIC's
        # checkpoint gates its refresh from a 2 m floor, LET-V's keeps a track through 8 misses; both list each box
        # under its best two classes in the detection file, and each track under its two best in the tracking file)
        tracking=TrackingConfig(birth_score=0.3, report_score=0.25, max_misses=5, duplicate_radius=0.5,
                                refresh_radius=1.0, refresh_min_m=3.0, refresh_score=True, refresh_class=True,
                                refresh_min_score=0.25, refresh_from_motion=True, velocity_gain=0.2,
                                class_vote_decay=0.8, coasting_report_score=0.3, detection_classes=2,
                                track_classes=2),
    )


def tiny() -> ModelConfig:
    """The smallest sensible model, for tests (seconds per step on a CPU)."""
    pillar = dict(pillar_size=(1.6, 1.6), max_points_per_pillar=16, max_pillars_train=2000, max_pillars_test=2000,
                  out_channels=16, bn_momentum=0.1)
    return ModelConfig(
        vehicle_pillars=PillarConfig(point_cloud_range=VEHICLE_RANGE, **pillar),
        infrastructure_pillars=PillarConfig(point_cloud_range=INFRASTRUCTURE_RANGE, **pillar),
        trunk=TrunkConfig(stage_channels=(16, 32, 32), stage_layers=(1, 1, 1), fpn_channels=32, extra_levels=1,
                          bn_momentum=0.1),
        encoder=BEVEncoderConfig(bev_shape=(32, 32), embed_dims=32, num_layers=1, num_heads=2, ffn_dims=64,
                                 tsa_points=2, cross_points=2, height_anchors=2, dropout=0.0),
        decoder=DecoderConfig(num_queries=50, num_layers=2, num_heads=2, ffn_dims=64, num_points=2, dropout=0.0),
    )


PRESETS = {"paper": paper, "small": small, "tiny": tiny}


def preset(name: str) -> ModelConfig:
    """The named preset; raises ConfigError naming the valid presets on a typo."""
    try:
        return PRESETS[name]()
    except KeyError:
        raise ConfigError(f"unknown model preset {name!r}; expected one of {sorted(PRESETS)}") from None


#: model-config fields (by name, any section) that may be 0; every other integer size or count is >= 1
_MAY_BE_ZERO = {"extra_levels", "memory_bank_len", "max_misses", "levels", "bottleneck_channels", "zstd_level"}
#: float fields that are fractions: (low, high, high excluded)
_FRACTIONS = {"dropout": (0.0, 1.0, True), "bn_momentum": (0.0, 1.0, False), "focal_alpha": (0.0, 1.0, False),
              "sparsity_threshold": (0.0, 1.0, True), "class_vote_decay": (0.0, 1.0, True)}


def check_model_ranges(cfg: ModelConfig) -> None:
    """Refuse a model configuration whose sizes or weights are outside their meaning (the message names
    the key as ``model.SECTION.FIELD``): integer sizes and counts >= 1 (``extra_levels``,
    ``memory_bank_len``, ``max_misses`` >= 0), every tuple entry of a size likewise, pillar sizes > 0,
    dropout in [0, 1), batch-norm momentum and focal alpha in [0, 1], every other number (loss weights,
    costs, radii, thresholds) >= 0, and each range's maximum above its minimum. Raises ConfigError."""
    for section in fields(cfg):
        sub = getattr(cfg, section.name)
        if not is_dataclass(sub):
            continue
        for f in fields(sub):
            value, key = getattr(sub, f.name), f"model.{section.name}.{f.name}"
            if isinstance(value, bool) or isinstance(value, enum.Enum):
                continue
            if f.name.endswith("_range"):
                if any(hi <= lo for lo, hi in zip(value[:3], value[3:])):
                    raise ConfigError(f"{key}: expected (x_min, y_min, z_min, x_max, y_max, z_max) with each max "
                                      f"above its min, got {list(value)}")
                continue
            values = value if isinstance(value, tuple) else (value,)
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                continue
            if f.name in _FRACTIONS:
                lo, hi, open_top = _FRACTIONS[f.name]
                if not all(lo <= v < hi if open_top else lo <= v <= hi for v in values):
                    raise ConfigError(f"{key}: expected a value in [{lo:g}, {hi:g}{')' if open_top else ']'}, "
                                      f"got {value!r}")
            elif all(isinstance(v, int) for v in values):
                low = 0 if f.name in _MAY_BE_ZERO else 1
                if any(v < low for v in values):
                    raise ConfigError(f"{key}: expected {'an integer' if len(values) == 1 else 'integers'} >= {low}, "
                                      f"got {value!r}")
            elif f.name == "pillar_size":
                if any(v <= 0 for v in values):
                    raise ConfigError(f"{key}: expected sizes > 0 (metres), got {list(value)}")
            elif any(v < 0 for v in values):
                raise ConfigError(f"{key}: expected a value >= 0, got {value!r}")
