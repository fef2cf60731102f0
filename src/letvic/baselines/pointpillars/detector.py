"""The PointPillars detector (Lang et al. 2019) on LET-VIC's pillar encoders and shared BEV trunk, with
vehicle-only, early, intermediate and late cooperative fusion.

Pipeline of one side: :class:`~letvic.models.pillars.PillarEncoder` (one instance per agent role)
-> :class:`~letvic.models.trunk.BEVTrunk` (one set of weights for both sides) -> its finest FPN level
(stride ``trunk.stage_strides[0]``, the resolution PointPillars' own head works at) ->
:class:`~.head.AnchorHead`. Fusion (``cfg.fusion``):

- VEHICLE: the vehicle sweep only.
- EARLY: infrastructure points moved into the vehicle LiDAR frame with ``T_veh_from_inf`` and
  appended to the vehicle points before pillarisation (vehicle range and encoder).
- INTERMEDIATE: the infrastructure sweep through its own pillar encoder and the shared trunk, its
  finest level warped into the vehicle grid (:func:`~.fusion.warp_to_grid`) and fused
  (:mod:`.fusion`) before the head.
- LATE: each side detected on its own grid by the shared trunk and head (own pillar encoder and
  anchors heights), the infrastructure boxes moved into the vehicle frame (``Boxes3D.transform``)
  and merged with the vehicle's by score-aware NMS (:func:`~.nms.merge_detections`). In training,
  the infrastructure side learns from the infrastructure's own labels (exact at its sweep time).

Frames come from :class:`letvic.data.spd_reader.SPDDataset`, so latency (a delayed infrastructure
sweep with its ``T_veh_from_inf``) and calibration error enter as for LET-VIC; a frame without an
infrastructure sweep runs vehicle-only. Inputs are prepared by LET-VIC's
:func:`letvic.models.inputs.prepare_inputs`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from letvic.baselines.pointpillars.anchors import Anchors, assign_targets, make_anchors
from letvic.baselines.pointpillars.box_coder import apply_direction, decode
from letvic.baselines.pointpillars.config import FusionMode, PointPillarsConfig
from letvic.baselines.pointpillars.fusion import build_fusion, warp_to_grid
from letvic.baselines.pointpillars.head import AnchorHead, HeadOutput
from letvic.baselines.pointpillars.loss import DetectionLoss, side_loss
from letvic.baselines.pointpillars.nms import merge_detections, multiclass_nms
from letvic.data.objects import Detections
from letvic.data.structures import AgentRole, CooperativeFrame, ObjectLabels
from letvic.errors import ConfigError
from letvic.geometry.bev_grid import BEVGrid
from letvic.geometry.boxes import Boxes3D
from letvic.models.box_coder import boxes_to_tensor
from letvic.models.inputs import ModelInputs, prepare_inputs
from letvic.models.pillars import PillarEncoder
from letvic.models.trunk import BEVTrunk


@dataclass
class SideOutput:
    """Head outputs of one side's grid.

    Attributes:
        role: which side's grid (the vehicle's, or the infrastructure's in late fusion).
        head: the raw outputs (batch of one).
        anchors: the anchors they refer to (in ``role.lidar_frame``).
    """

    role: AgentRole
    head: HeadOutput
    anchors: Anchors


def head_grid(pillar_grid: BEVGrid, stride: int) -> BEVGrid:
    """The head's feature grid: the pillar canvas range at ``stride`` x the pillar size."""
    return pillar_grid.with_cell((pillar_grid.cell_x * stride, pillar_grid.cell_y * stride))


def _label_tensors(labels: ObjectLabels, classes: tuple[str, ...], grid: BEVGrid,
                   device: torch.device) -> tuple[Tensor, Tensor]:
    """(G, 9) boxes and (G,) class indices of the labels of ``classes`` whose centre lies in ``grid``."""
    c = labels.boxes.center
    keep = np.array([n in classes for n in labels.class_name], dtype=bool)
    if len(labels):
        keep &= (c[:, 0] >= grid.x_min) & (c[:, 0] < grid.x_max) & (c[:, 1] >= grid.y_min) & (c[:, 1] < grid.y_max)
    sel = labels.select(keep)
    idx = torch.as_tensor([classes.index(n) for n in sel.class_name], dtype=torch.long, device=device)
    return boxes_to_tensor(sel.boxes, device), idx.reshape(-1)


def decode_head(side: SideOutput, cfg: PointPillarsConfig) -> Detections:
    """Scored, NMS-filtered detections of one side's head outputs (batch of one), in that side's LiDAR
    frame: scores >= ``cfg.score_threshold``, the best ``cfg.nms_pre`` anchors decoded, the heading put
    into the predicted half-turn, rotated NMS per class at ``cfg.nms_iou``, at most ``cfg.max_boxes``.
    Shared by every anchor-head detector of ``letvic.baselines`` (PointPillars, FFNet, V2VNet)."""
    scores = torch.sigmoid(side.head.cls_logits[0].detach().float())
    cand = torch.nonzero(scores >= cfg.score_threshold).squeeze(1)
    cand = cand[torch.argsort(scores[cand], descending=True)[: cfg.nms_pre]]
    anchors = side.anchors.boxes[cand]
    boxes = decode(side.head.box_deltas[0, cand].detach().float(), anchors)
    direction = side.head.dir_logits[0, cand].detach().argmax(-1)
    yaw = apply_direction(boxes[:, 6], direction, cfg.loss.dir_offset)
    b = torch.cat([boxes[:, :6], yaw[:, None]], 1).double().cpu().numpy()
    s = scores[cand].double().cpu().numpy()
    labels = side.anchors.labels[cand].cpu().numpy()
    keep = multiclass_nms(b[:, [0, 1, 3, 4, 6]], s, labels, cfg.nms_iou)[: cfg.max_boxes]
    boxes3d = Boxes3D(b[keep, :3], b[keep, 3:6], b[keep, 6], frame=side.role.lidar_frame)
    return Detections.from_class_indices(boxes3d, labels[keep], s[keep], cfg.classes)


class PointPillars(nn.Module):
    """PointPillars with cooperative fusion (see the module docstring).

    Args:
        cfg: the configuration (``letvic.baselines.pointpillars.config``).
    """

    def __init__(self, cfg: PointPillarsConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.vehicle_pillars = PillarEncoder(cfg.vehicle_pillars)
        self.infrastructure_pillars = (PillarEncoder(cfg.infrastructure_pillars) if cfg.uses_infrastructure_encoder
                                       else None)
        self.trunk = BEVTrunk(cfg.trunk, cfg.vehicle_pillars.out_channels)
        self.fusion = build_fusion(cfg.bev_fusion, cfg.trunk.fpn_channels) if cfg.fusion is FusionMode.INTERMEDIATE \
            else None
        self.head = AnchorHead(cfg.trunk.fpn_channels, cfg.anchors.per_location)
        self.vehicle_grid = head_grid(self.vehicle_pillars.grid, cfg.head_stride)
        veh = make_anchors(self.vehicle_grid, cfg.anchors, cfg.anchors.z_vehicle)
        self.register_buffer("vehicle_anchor_boxes", veh.boxes, persistent=False)
        self.register_buffer("vehicle_anchor_labels", veh.labels, persistent=False)
        self.infrastructure_grid = None
        if self.infrastructure_pillars is not None:
            self.infrastructure_grid = head_grid(self.infrastructure_pillars.grid, cfg.head_stride)
            inf = make_anchors(self.infrastructure_grid, cfg.anchors, cfg.anchors.z_infrastructure)
            self.register_buffer("infrastructure_anchor_boxes", inf.boxes, persistent=False)
            self.register_buffer("infrastructure_anchor_labels", inf.labels, persistent=False)

    # ----------------------------------------------------------------------------------------------
    @property
    def device(self) -> torch.device:
        return self.head.cls.weight.device

    @property
    def classes(self) -> tuple[str, ...]:
        return self.cfg.classes

    def anchors(self, role: AgentRole) -> Anchors:
        """The anchors of a side's head grid (in that side's LiDAR frame)."""
        a = self.cfg.anchors.per_location
        if role is AgentRole.VEHICLE:
            return Anchors(self.vehicle_anchor_boxes, self.vehicle_anchor_labels, self.vehicle_grid, a)
        if self.infrastructure_grid is None:
            raise ValueError(f"fusion {self.cfg.fusion.value!r} has no infrastructure head grid")
        return Anchors(self.infrastructure_anchor_boxes, self.infrastructure_anchor_labels, self.infrastructure_grid, a)

    def prepare(self, frame: CooperativeFrame, with_gt: bool = True) -> ModelInputs:
        """Tensors of one frame (LET-VIC's preparation; GT outside the vehicle range dropped)."""
        return prepare_inputs(frame, self.cfg.classes, self.device, bev_grid=self.vehicle_pillars.grid, with_gt=with_gt)

    def _features(self, encoder: PillarEncoder, points: Tensor, grid: BEVGrid) -> Tensor:
        """(1, C, H, W) finest FPN level of one sweep."""
        return self._check(self.trunk(encoder([points]))[0], grid)

    @staticmethod
    def _check(feats: Tensor, grid: BEVGrid) -> Tensor:
        if tuple(feats.shape[-2:]) != grid.shape:
            raise ConfigError(f"pointpillars: head features are {tuple(feats.shape[-2:])} cells but the head grid is "
                              f"{grid.shape}; the range must be a multiple of pillar_size x stage_strides[0]")
        return feats

    def _both_features(self, inputs: ModelInputs) -> tuple[Tensor, Tensor]:
        """Finest FPN level of the vehicle and the infrastructure sweep, (1, C, H, W) each.

        Same-shaped canvases go through the shared trunk as one batch of two, so that its BatchNorm
        normalises both sides with the same statistics in training as at inference (see
        ``letvic.models.letvic.LETVIC.side_features``).
        """
        veh = self.vehicle_pillars([inputs.vehicle_points])
        inf = self.infrastructure_pillars([inputs.infrastructure_points])
        if veh.shape == inf.shape:
            both = self.trunk(torch.cat([veh, inf]))[0]
            veh_feats, inf_feats = both[:1], both[1:]
        else:
            veh_feats, inf_feats = self.trunk(veh)[0], self.trunk(inf)[0]
        return self._check(veh_feats, self.vehicle_grid), self._check(inf_feats, self.infrastructure_grid)

    def forward(self, inputs: ModelInputs) -> list[SideOutput]:
        """Head outputs of one prepared frame: the vehicle grid, plus the infrastructure grid in late fusion
        when the frame has an infrastructure sweep."""
        cfg = self.cfg
        veh_points = inputs.vehicle_points
        has_inf = inputs.has_infrastructure and cfg.fusion is not FusionMode.VEHICLE
        inf_feats = None
        match cfg.fusion:
            case FusionMode.LATE if has_inf:
                fused, inf_feats = self._both_features(inputs)
            case FusionMode.VEHICLE | FusionMode.LATE:
                fused = self._features(self.vehicle_pillars, veh_points, self.vehicle_grid)
            case FusionMode.EARLY:
                if has_inf:
                    T_veh_from_inf = torch.linalg.inv(inputs.T_inf_from_veh[0].double())
                    inf = inputs.infrastructure_points
                    xyz = inf[:, :3].double() @ T_veh_from_inf[:3, :3].T + T_veh_from_inf[:3, 3]
                    veh_points = torch.cat([veh_points, torch.cat([xyz.to(inf.dtype), inf[:, 3:]], 1)], 0)
                fused = self._features(self.vehicle_pillars, veh_points, self.vehicle_grid)
            case FusionMode.INTERMEDIATE:
                if has_inf:
                    veh, inf = self._both_features(inputs)
                    warped, coverage = warp_to_grid(inf, self.infrastructure_grid, self.vehicle_grid,
                                                    inputs.T_inf_from_veh)
                    fused = self.fusion(veh, warped, coverage)
                else:
                    fused = self.fusion(self._features(self.vehicle_pillars, veh_points, self.vehicle_grid), None, None)
        outs = [SideOutput(AgentRole.VEHICLE, self.head(fused), self.anchors(AgentRole.VEHICLE))]
        if inf_feats is not None:
            outs.append(SideOutput(AgentRole.INFRASTRUCTURE, self.head(inf_feats),
                                   self.anchors(AgentRole.INFRASTRUCTURE)))
        return outs

    # ----------------------------------------------------------------------------------------------
    def loss(self, frame: CooperativeFrame) -> DetectionLoss:
        """Training loss of one labelled frame (sum over the sides detected; each normalised by its positives)."""
        inputs = self.prepare(frame, with_gt=True)
        total = None
        for side in self(inputs):
            if side.role is AgentRole.VEHICLE:
                boxes, labels = inputs.gt.boxes, inputs.gt.labels
            else:
                boxes, labels = _label_tensors(frame.infrastructure.labels, self.cfg.classes,
                                               self.infrastructure_pillars.grid, self.device)
            targets = assign_targets(side.anchors, boxes, labels, self.cfg.anchors)
            part = side_loss(side.head, side.anchors, targets, self.cfg.loss, int(labels.shape[0]))
            total = part if total is None else total + part
        return total

    def decode_side(self, side: SideOutput) -> Detections:
        """Scored, NMS-filtered detections of one side, in that side's LiDAR frame."""
        return decode_head(side, self.cfg)

    def reset(self) -> None:
        """Start of a sequence (:class:`letvic.baselines.pipeline.FrameDetector`): nothing to reset, a
        single-frame detector keeps no state between frames."""

    def vehicle_only(self, frame: CooperativeFrame) -> bool:
        """True when ``frame`` is detected from the vehicle sweep alone: it has no infrastructure sweep,
        or this detector never reads one (``FusionMode.VEHICLE``)."""
        return frame.infrastructure is None or self.cfg.fusion is FusionMode.VEHICLE

    @torch.no_grad()
    def detect(self, frame: CooperativeFrame | ModelInputs, T_veh_from_inf: np.ndarray | None = None) -> Detections:
        """Detections of one frame in the vehicle LiDAR frame (call ``eval()`` first for inference).

        Args:
            frame: the cooperative frame (or inputs prepared by :meth:`prepare`).
            T_veh_from_inf: with prepared inputs in late fusion, the float64 transform for the
                infrastructure boxes (default: the inverse of ``inputs.T_inf_from_veh``).
        """
        if isinstance(frame, CooperativeFrame):
            inputs = self.prepare(frame, with_gt=False)
            T_veh_from_inf = frame.T_veh_from_inf
        else:
            inputs = frame
        parts = []
        for side in self(inputs):
            dets = self.decode_side(side)
            if side.role is AgentRole.INFRASTRUCTURE:
                if T_veh_from_inf is None:
                    T_veh_from_inf = np.linalg.inv(inputs.T_inf_from_veh[0].double().cpu().numpy())
                dets = dets.transform(T_veh_from_inf, AgentRole.VEHICLE.lidar_frame)
            parts.append(dets)
        if len(parts) == 1:
            return parts[0]
        return merge_detections(parts, self.cfg.late_merge_iou, self.cfg.max_boxes)
