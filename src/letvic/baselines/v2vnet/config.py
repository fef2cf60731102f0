"""Typed configuration of the V2VNet baseline (Wang et al., "V2VNet: Vehicle-to-Vehicle
Communication for Joint Perception and Prediction", ECCV 2020), in OpenCOOD's PointPillars form.

The detector part (classes, pillar nets, trunk, anchors, losses, post-processing) is a
:class:`~letvic.baselines.pointpillars.config.PointPillarsConfig` of the same preset in
intermediate fusion: per-side pillar nets, one shared trunk (as PointPillars' intermediate fusion
and OpenCOOD's V2VNet: one backbone for every agent).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from letvic.baselines.pointpillars.config import FusionMode, PointPillarsConfig
from letvic.baselines.pointpillars.config import preset as pointpillars_preset
from letvic.errors import ConfigError


class Aggregation(enum.Enum):
    """How a node combines its incoming messages: MEAN (the paper's masked average, OpenCOOD's "avg")
    or MAX (masked element-wise maximum, CoAlign's DAIR-V2X setting)."""

    MEAN = "mean"
    MAX = "max"


@dataclass(frozen=True)
class V2VNetConfig:
    """The whole V2VNet baseline.

    Attributes:
        detector: pillars, trunk, anchors, losses, post-processing; ``fusion`` must be ``intermediate``.
        state_channels: channels of a node state (the trunk map shrunk by a stride-2 Conv3x3, OpenCOOD's
            ``shrink_header``); this map is what the infrastructure sends.
        rounds: message-passing rounds (OpenCOOD / CoAlign: 2).
        aggregation: MEAN or MAX over the valid messages of a cell.
        kernel: kernel size of the message CNN and of the ConvGRU.
    """

    detector: PointPillarsConfig = field(default_factory=lambda: pointpillars_preset("small", FusionMode.INTERMEDIATE))
    state_channels: int = 32
    rounds: int = 2
    aggregation: Aggregation = Aggregation.MEAN
    kernel: int = 3

    def __post_init__(self) -> None:
        if self.detector.fusion is not FusionMode.INTERMEDIATE:
            raise ConfigError(f"v2vnet.detector.fusion must be 'intermediate' (both sides' pillar nets), got "
                              f"{self.detector.fusion.value!r}")
        if not isinstance(self.aggregation, Aggregation):
            raise ConfigError(f"v2vnet.aggregation must be one of {[a.value for a in Aggregation]}, "
                              f"got {self.aggregation!r}")
        for name, low in (("state_channels", 1), ("rounds", 1), ("kernel", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(f"v2vnet.{name}: expected an integer >= {low}, got {value!r}")
        if self.kernel % 2 == 0:
            raise ConfigError(f"v2vnet.kernel: expected an odd kernel size, got {self.kernel}")
        for side, pillars in (("vehicle", self.detector.vehicle_pillars),
                              ("infrastructure", self.detector.infrastructure_pillars)):
            rows, cols = pillars.grid.shape
            if (rows // self.detector.head_stride) % 2 or (cols // self.detector.head_stride) % 2:
                raise ConfigError(f"v2vnet: the {side} head grid must have an even number of cells per axis "
                                  "(the node states are at half its resolution)")


def preset(name: str) -> V2VNetConfig:
    """V2VNet on the PointPillars preset ``name`` (``small``, ``tiny``); ConfigError on a typo."""
    detector = pointpillars_preset(name, FusionMode.INTERMEDIATE)
    return V2VNetConfig(detector=detector, state_channels=max(8, detector.trunk.fpn_channels // 2))
