"""Typed configuration of the FFNet baseline (Yu et al., "Flow-Based Feature Fusion for
Vehicle-Infrastructure Cooperative 3D Object Detection", NeurIPS 2023): stages, compressor, presets.

The detector part (classes, pillar nets, trunk, anchors, losses, post-processing) is a
:class:`~letvic.baselines.pointpillars.config.PointPillarsConfig` of the same preset in
intermediate fusion (so both sides' pillar nets are checked); FFNet builds one pillar net and one
trunk *per side* from it (the release has separate vehicle and infrastructure branches).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from letvic.baselines.pointpillars.config import FusionMode, PointPillarsConfig
from letvic.baselines.pointpillars.config import preset as pointpillars_preset
from letvic.errors import ConfigError


class FFNetStage(enum.Enum):
    """Which part trains (and how the model infers).

    FUSION (stage 1, the release's ``V2XVoxelNet``): both encoders, the compressor, the fusion and
    the head learn from the labels; at inference the last received infrastructure map is fused as it
    is (the release's "Async" test mode: no prediction). FLOW (stage 2, ``FeatureFlowNet``): only the
    feature-flow generator learns, self-supervised (no labels), everything else frozen; at inference
    the infrastructure map is extrapolated to the vehicle's time with the flow (``FlowPred``).
    """

    FUSION = "fusion"
    FLOW = "flow"

    @classmethod
    def parse(cls, text: str) -> FFNetStage:
        for s in cls:
            if text in (s.value, s.name):
                return s
        raise ConfigError(f"unknown FFNet stage {text!r}; expected one of {[s.value for s in cls]}")


@dataclass(frozen=True)
class CompressorConfig:
    """The learned encoder / decoder of an infrastructure map (the release's ``ReduceInfTC``).

    Encoder: Conv3x3 (C -> hidden) + BN + ReLU, then ``downsample`` x [Conv3x3 stride 2 + BN + ReLU],
    the last to ``latent_channels``; decoder: the mirror with transposed convolutions. The latent
    ``(latent_channels, H / 2**downsample, W / 2**downsample)`` is what is sent (the release: 12 x 36 x 36
    from a 384 x 288 x 288 map; ``small``: 12 x 32 x 32 from 64 x 64 x 64).

    Attributes:
        latent_channels: channels of the transmitted latent.
        hidden_channels: channels between the map and the latent.
        downsample: stride-2 stages (>= 1); the head grid must divide by ``2**downsample``.
    """

    latent_channels: int = 12
    hidden_channels: int = 32
    downsample: int = 1

    def check(self) -> None:
        for name in ("latent_channels", "hidden_channels", "downsample"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"ffnet.compressor.{name}: expected an integer >= 1, got {value!r}")


@dataclass(frozen=True)
class FFNetConfig:
    """The whole FFNet baseline.

    Attributes:
        detector: pillars, trunk (one instance per side), anchors, losses, post-processing; its
            ``fusion`` must be ``intermediate``.
        compressor: the infrastructure map's encoder / decoder (the flow generator has its own of the
            same shape).
        stage: FUSION (stage 1) or FLOW (stage 2); see :class:`FFNetStage`.
        max_flow_ratio: the extrapolation factor ``(t_vehicle - t1) / (t1 - t0)`` is clipped to
            [0, this] (a stale or irregular sweep pair cannot blow the map up).
        max_pair_gap_s: the previous infrastructure sweep t0 is used for the flow only when
            ``t1 - t0`` is in (0, this] seconds (else no flow is sent: the map is fused as it is).
    """

    detector: PointPillarsConfig = field(default_factory=lambda: pointpillars_preset("small", FusionMode.INTERMEDIATE))
    compressor: CompressorConfig = field(default_factory=CompressorConfig)
    stage: FFNetStage = FFNetStage.FUSION
    max_flow_ratio: float = 5.0
    max_pair_gap_s: float = 0.35

    def __post_init__(self) -> None:
        if not isinstance(self.stage, FFNetStage):
            raise ConfigError(f"ffnet.stage must be one of {[s.value for s in FFNetStage]}, got {self.stage!r}")
        if self.detector.fusion is not FusionMode.INTERMEDIATE:
            raise ConfigError(f"ffnet.detector.fusion must be 'intermediate' (both sides' pillar nets), got "
                              f"{self.detector.fusion.value!r}")
        self.compressor.check()
        for name in ("max_flow_ratio", "max_pair_gap_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
                raise ConfigError(f"ffnet.{name}: expected a finite number > 0, got {value!r}")
        factor = 2 ** self.compressor.downsample
        for side, pillars in (("vehicle", self.detector.vehicle_pillars),
                              ("infrastructure", self.detector.infrastructure_pillars)):
            rows, cols = pillars.grid.shape
            h, w = rows // self.detector.head_stride, cols // self.detector.head_stride
            if h % factor or w % factor:
                raise ConfigError(f"ffnet.compressor.downsample={self.compressor.downsample}: the {side} head grid "
                                  f"({h} x {w} cells) must divide by {factor}")


def preset(name: str, stage: FFNetStage | str = FFNetStage.FUSION) -> FFNetConfig:
    """FFNet on the PointPillars preset ``name`` (``small``, ``tiny``); ConfigError on a typo."""
    stage = stage if isinstance(stage, FFNetStage) else FFNetStage.parse(stage)
    return FFNetConfig(detector=pointpillars_preset(name, FusionMode.INTERMEDIATE), stage=stage)
