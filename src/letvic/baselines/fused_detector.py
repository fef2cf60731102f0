"""The anchor-head detector on one fused vehicle-grid BEV map: the common part of FFNet and V2VNet.

Both cooperative baselines differ only in how they build the vehicle's BEV map from the two sweeps
(FFNet: a compressed, flow-predicted infrastructure map warped and concatenated; V2VNet: graph
message passing). What follows is PointPillars' (:mod:`letvic.baselines.pointpillars`): the anchor
grid on the vehicle's head grid, :class:`~letvic.baselines.pointpillars.head.AnchorHead`, target
assignment, losses and post-processing (:func:`~letvic.baselines.pointpillars.detector.decode_head`).
A subclass implements :meth:`FusedMapDetector.fused_map`; this class gives it ``loss``, ``detect``
and the :class:`letvic.baselines.pipeline.FrameDetector` interface. A frame without an
infrastructure sweep is detected from the vehicle features alone (``vehicle_only``, counted by the
pipeline as ``vehicle_only_frames``).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from letvic.baselines.pointpillars.anchors import Anchors, assign_targets, make_anchors
from letvic.baselines.pointpillars.config import PointPillarsConfig
from letvic.baselines.pointpillars.detector import SideOutput, decode_head, head_grid
from letvic.baselines.pointpillars.head import AnchorHead
from letvic.baselines.pointpillars.loss import DetectionLoss, side_loss
from letvic.data.objects import Detections
from letvic.data.structures import AgentRole, CooperativeFrame
from letvic.errors import ConfigError
from letvic.geometry.bev_grid import BEVGrid
from letvic.models.inputs import ModelInputs, prepare_inputs


def check_head_map(features: Tensor, grid: BEVGrid, what: str) -> Tensor:
    """``features`` (B, C, H, W) unchanged if (H, W) is ``grid.shape``; else ConfigError naming ``what``."""
    if tuple(features.shape[-2:]) != grid.shape:
        raise ConfigError(f"{what}: features are {tuple(features.shape[-2:])} cells but the head grid is "
                          f"{grid.shape}; the range must be a multiple of pillar_size x stage_strides[0]")
    return features


class FusedMapDetector(nn.Module):
    """PointPillars' head on the map :meth:`fused_map` returns (vehicle head grid, ``trunk.fpn_channels``).

    Args:
        detector: the PointPillars part of the configuration (classes, pillars, trunk, anchors, loss,
            post-processing); only its vehicle-side anchors are used.
    """

    def __init__(self, detector: PointPillarsConfig) -> None:
        super().__init__()
        self.detector_cfg = detector
        self.head = AnchorHead(detector.trunk.fpn_channels, detector.anchors.per_location)
        self.vehicle_grid = head_grid(detector.vehicle_pillars.grid, detector.head_stride)
        self.infrastructure_grid = head_grid(detector.infrastructure_pillars.grid, detector.head_stride)
        anchors = make_anchors(self.vehicle_grid, detector.anchors, detector.anchors.z_vehicle)
        self.register_buffer("vehicle_anchor_boxes", anchors.boxes, persistent=False)
        self.register_buffer("vehicle_anchor_labels", anchors.labels, persistent=False)

    @property
    def device(self) -> torch.device:
        return self.head.cls.weight.device

    @property
    def classes(self) -> tuple[str, ...]:
        return self.detector_cfg.classes

    def anchors(self) -> Anchors:
        """The anchors of the vehicle head grid (vehicle LiDAR frame)."""
        return Anchors(self.vehicle_anchor_boxes, self.vehicle_anchor_labels, self.vehicle_grid,
                       self.detector_cfg.anchors.per_location)

    def prepare(self, frame: CooperativeFrame, with_gt: bool = True) -> ModelInputs:
        """Tensors of one frame (LET-VIC's preparation; GT outside the vehicle range dropped)."""
        return prepare_inputs(frame, self.classes, self.device, bev_grid=self.detector_cfg.vehicle_pillars.grid,
                              with_gt=with_gt)

    def fused_map(self, inputs: ModelInputs) -> Tensor:
        """(1, C, H, W) map on the vehicle head grid from one prepared frame (vehicle features alone when
        ``inputs.infrastructure_points`` is None)."""
        raise NotImplementedError

    def forward(self, inputs: ModelInputs) -> SideOutput:
        """Head outputs of one prepared frame on the vehicle grid."""
        fused = check_head_map(self.fused_map(inputs), self.vehicle_grid, type(self).__name__.lower())
        return SideOutput(AgentRole.VEHICLE, self.head(fused), self.anchors())

    def loss(self, frame: CooperativeFrame) -> DetectionLoss:
        """PointPillars' training loss of one labelled frame on the cooperative GT (vehicle range)."""
        inputs = self.prepare(frame, with_gt=True)
        side = self(inputs)
        targets = assign_targets(side.anchors, inputs.gt.boxes, inputs.gt.labels, self.detector_cfg.anchors)
        return side_loss(side.head, side.anchors, targets, self.detector_cfg.loss, int(inputs.gt.labels.shape[0]))

    @torch.no_grad()
    def detect(self, frame: CooperativeFrame) -> Detections:
        """Detections of one frame in the vehicle LiDAR frame (call ``eval()`` first for inference)."""
        return decode_head(self(self.prepare(frame, with_gt=False)), self.detector_cfg)

    def reset(self) -> None:
        """Start of a sequence (:class:`letvic.baselines.pipeline.FrameDetector`); stateless by default."""

    def vehicle_only(self, frame: CooperativeFrame) -> bool:
        """True when ``frame`` has no infrastructure sweep (it is then detected from the vehicle alone)."""
        return frame.infrastructure is None
