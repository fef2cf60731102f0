"""PointPillars (Lang et al. 2019) on LET-VIC's pillar encoders and trunk, with cooperative fusion.

Modules: :mod:`.config` (``PointPillarsConfig``, ``FusionMode``, presets), :mod:`.anchors` (anchor
grid, assignment), :mod:`.bev_iou` (rotated BEV IoU), :mod:`.box_coder` (SECOND residuals,
direction bins), :mod:`.head` (the anchor head), :mod:`.loss`, :mod:`.nms` (rotated NMS, late-fusion
merge), :mod:`.fusion` (BEV warp, fusion modules), :mod:`.detector` (``PointPillars``),
:mod:`.training` (the engine's frame-wise forward). See docs/baselines.md.
"""

from letvic.baselines.pointpillars.config import (
    AnchorConfig,
    BEVFusionKind,
    DetectionLossConfig,
    FusionMode,
    PointPillarsConfig,
    preset,
)
from letvic.baselines.pointpillars.detector import PointPillars, SideOutput

__all__ = [
    "AnchorConfig",
    "BEVFusionKind",
    "DetectionLossConfig",
    "FusionMode",
    "PointPillars",
    "PointPillarsConfig",
    "SideOutput",
    "preset",
]
