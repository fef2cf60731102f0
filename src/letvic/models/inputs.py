"""Conversion of one :class:`~letvic.data.structures.CooperativeFrame` (numpy) into model tensors on a device.

Produces the points of each side, the vehicle -> infrastructure transform, the relative time of the
infrastructure sweep, the ego motion since the previous frame (from ``T_world_from_lidar`` of the two
vehicle sweeps) and, when the frame has labels, the ground truth as tensors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from letvic.data.structures import CooperativeFrame
from letvic.geometry.bev_grid import BEVGrid
from letvic.geometry.transforms import compose, invert
from letvic.models.box_coder import boxes_to_tensor


@dataclass
class GroundTruth:
    """Ground-truth objects of one frame, in the vehicle LiDAR frame.

    Attributes:
        boxes: (G, 9) box tensor ``cx, cy, cz, l, w, h, yaw, vx, vy`` (metres, radians, m/s).
        labels: (G,) long class index into ``ModelConfig.classes``.
        track_ids: G track-id strings, unique per object within a sequence.
    """

    boxes: Tensor
    labels: Tensor
    track_ids: tuple[str, ...]

    def __len__(self) -> int:
        return self.boxes.shape[0]


@dataclass
class ModelInputs:
    """Everything :meth:`LETVIC.step` needs from one cooperative frame, as tensors on one device.

    Attributes:
        vehicle_points: (N, 4) float32 x, y, z, intensity in the vehicle LiDAR frame.
        infrastructure_points: (M, 4) float32 in the infrastructure LiDAR frame, or None (vehicle-only).
        T_inf_from_veh: (1, 4, 4) float32, or None with the infrastructure.
        infrastructure_time_offset_s: (1,) float32 ``t_veh - t_inf`` in seconds (the latency, >= 0), or None.
        timestamp: vehicle sweep time in seconds.
        T_world_from_veh: (4, 4) float64 numpy pose of the vehicle LiDAR.
        T_prev_from_curr: (1, 4, 4) float32 current vehicle LiDAR -> previous one, or None on a
            clip's first frame.
        dt: seconds since the previous frame (0.0 on the first frame).
        gt: the ground truth, or None when the frame is unlabelled.
        sequence_id, frame_id: of the vehicle sweep.
        infrastructure_levels: the roadside half's output received from the roadside unit
            (:meth:`LETVIC.roadside_features`: L maps (1, C, H_l, W_l) in the infrastructure's BEV) in place
            of ``infrastructure_points`` (then None), with ``T_inf_from_veh`` and
            ``infrastructure_time_offset_s`` set from the message; None otherwise (the cooperative runtime,
            :mod:`letvic.runtime`).
    """

    vehicle_points: Tensor
    infrastructure_points: Tensor | None
    T_inf_from_veh: Tensor | None
    infrastructure_time_offset_s: Tensor | None
    timestamp: float
    T_world_from_veh: np.ndarray
    T_prev_from_curr: Tensor | None
    dt: float
    gt: GroundTruth | None
    sequence_id: str = ""
    frame_id: str = ""
    infrastructure_levels: list[Tensor] | None = None

    @property
    def has_infrastructure(self) -> bool:
        return self.infrastructure_points is not None

    @property
    def T_curr_from_prev(self) -> Tensor | None:
        """(1, 4, 4) previous vehicle LiDAR -> current, or None."""
        if self.T_prev_from_curr is None:
            return None
        return torch.linalg.inv(self.T_prev_from_curr.double()).to(self.T_prev_from_curr.dtype)


def ground_truth_tensors(frame: CooperativeFrame, classes: tuple[str, ...], device: torch.device | str,
                         bev_grid: BEVGrid | None = None) -> GroundTruth:
    """The frame's cooperative GT as tensors: unmapped classes dropped, and (with ``bev_grid``) objects whose
    centre lies outside the BEV's x, y range dropped (they cannot be predicted)."""
    gt = frame.gt
    if gt.boxes.frame != "vehicle_lidar":
        raise ValueError(f"cooperative GT must be in 'vehicle_lidar', got {gt.boxes.frame!r}")
    names = list(gt.class_name)
    keep = np.array([n in classes for n in names], dtype=bool)
    if bev_grid is not None and len(gt):
        c = gt.boxes.center
        keep &= ((c[:, 0] >= bev_grid.x_min) & (c[:, 0] < bev_grid.x_max)
                 & (c[:, 1] >= bev_grid.y_min) & (c[:, 1] < bev_grid.y_max))
    sel = gt.select(keep)
    labels = torch.as_tensor([classes.index(n) for n in sel.class_name], dtype=torch.long, device=device)
    return GroundTruth(boxes_to_tensor(sel.boxes, device), labels.reshape(-1), tuple(str(t) for t in sel.track_id))


def prepare_inputs(frame: CooperativeFrame, classes: tuple[str, ...], device: torch.device | str = "cpu",
                   prev_T_world_from_veh: np.ndarray | None = None, prev_timestamp: float | None = None,
                   bev_grid: BEVGrid | None = None, with_gt: bool = True) -> ModelInputs:
    """Convert one cooperative frame.

    Args:
        frame: the frame (vehicle sweep, optional infrastructure sweep, GT in the vehicle frame).
        classes: model classes (label order).
        device: where the tensors go.
        prev_T_world_from_veh, prev_timestamp: pose and time of the previous frame of the clip (None on
            the first frame: no ego motion, dt = 0).
        bev_grid: the model's BEV grid, used to drop GT outside the BEV.
        with_gt: convert the GT (False for unlabelled inference).
    """
    veh = frame.vehicle
    f32 = dict(dtype=torch.float32, device=device)
    T_world_from_veh = veh.T_world_from_lidar
    if frame.infrastructure is not None:
        inf_points = torch.as_tensor(frame.infrastructure.points, **f32).reshape(-1, 4)
        T_inf_from_veh = torch.as_tensor(frame.T_inf_from_veh, **f32).reshape(1, 4, 4)
        offset = torch.tensor([float(frame.latency_s)], **f32)
    else:
        inf_points = T_inf_from_veh = offset = None
    if prev_T_world_from_veh is not None:
        T_prev_from_curr = torch.as_tensor(compose(invert(prev_T_world_from_veh), T_world_from_veh), **f32)[None]
        dt = float(veh.timestamp - prev_timestamp) if prev_timestamp is not None else 0.0
    else:
        T_prev_from_curr, dt = None, 0.0
    return ModelInputs(
        vehicle_points=torch.as_tensor(veh.points, **f32).reshape(-1, 4),
        infrastructure_points=inf_points,
        T_inf_from_veh=T_inf_from_veh,
        infrastructure_time_offset_s=offset,
        timestamp=float(veh.timestamp),
        T_world_from_veh=T_world_from_veh,
        T_prev_from_curr=T_prev_from_curr,
        dt=dt,
        gt=ground_truth_tensors(frame, classes, device, bev_grid) if with_gt else None,
        sequence_id=veh.sequence_id,
        frame_id=veh.frame_id,
    )
