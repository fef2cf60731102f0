"""The LET-VIC model cut at its message boundary: the roadside half and the vehicle half.

Roadside (:func:`roadside_features`): an infrastructure sweep -> :meth:`LETVIC.roadside_features` (the
infrastructure pillar net and the shared trunk) -> :class:`RoadsideFeatures`: the trunk's FPN maps and what
the vehicle needs to use them - the sweep's capture time, its pose ``T_world_from_inf`` and its ids.

Vehicle (:func:`vehicle_inputs`): a vehicle sweep and the received :class:`RoadsideFeatures` (or None:
vehicle-only) -> the :class:`~letvic.models.inputs.ModelInputs` of :meth:`LETVIC.step`, which is then
everything else (vehicle pillars and trunk, cooperative BEV encoder, decoder, lifecycle). The calibration is
computed as the dataset readers compute it: ``T_veh_from_inf = inv(T_world_from_veh) @ T_world_from_inf``
with the dataset's ``system_error_offset`` (dx, dy) added to its translation; the time offset is the
message's age at use, ``t_vehicle - t_infrastructure`` (seconds, both capture times).

With the same infrastructure sweep, the two halves give what ``letvic track`` gives for that frame
(``tests/runtime/test_split.py``): exactly up to the trunk running the two sides as one batch there, and to
float16 rounding when the message carries float16 features.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from letvic.data.structures import AgentFrame, CooperativeFrame, ObjectLabels
from letvic.geometry.transforms import invert
from letvic.models.inputs import ModelInputs
from letvic.models.letvic import LETVIC
from letvic.models.track_state import TrackState


@dataclass
class RoadsideFeatures:
    """What the roadside half produces for one infrastructure sweep (the content of a message).

    Attributes:
        levels: the trunk's L maps (1, C, H_l, W_l), finest first, on the infrastructure pillar grid.
        capture_time_s: the sweep's timestamp in seconds (the sensors' common clock).
        T_world_from_inf: (4, 4) float64 pose of the infrastructure LiDAR in the world.
        sequence_id, frame_id: the infrastructure sweep's ids.
    """

    levels: list[Tensor]
    capture_time_s: float
    T_world_from_inf: np.ndarray
    sequence_id: str
    frame_id: str


@torch.no_grad()
def roadside_features(model: LETVIC, sweep: AgentFrame) -> RoadsideFeatures:
    """The roadside half for one infrastructure sweep (the model in eval mode)."""
    points = torch.as_tensor(sweep.points, dtype=torch.float32, device=model.device).reshape(-1, 4)
    return RoadsideFeatures(levels=model.roadside_features(points), capture_time_s=float(sweep.timestamp),
                            T_world_from_inf=np.asarray(sweep.T_world_from_lidar, dtype=np.float64),
                            sequence_id=sweep.sequence_id, frame_id=sweep.frame_id)


def veh_from_inf(T_world_from_veh: np.ndarray, T_world_from_inf: np.ndarray,
                 system_error_offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """(4, 4) ``T_veh_from_inf`` through the world, with ``system_error_offset`` (dx, dy) metres added to its
    translation (the readers' convention, ``letvic.data.spd_reader``)."""
    T = invert(np.asarray(T_world_from_veh, dtype=np.float64)) @ np.asarray(T_world_from_inf, dtype=np.float64)
    T[0, 3] += system_error_offset[0]
    T[1, 3] += system_error_offset[1]
    return T


def vehicle_inputs(model: LETVIC, vehicle: AgentFrame, state: TrackState, received: RoadsideFeatures | None,
                   system_error_offset: tuple[float, float] = (0.0, 0.0)) -> ModelInputs:
    """The inputs of :meth:`LETVIC.step` for one vehicle sweep and the roadside features used with it.

    Args:
        model: the model (its device; a LET-V model ignores ``received``).
        vehicle: the vehicle sweep (points, pose, timestamp, ids).
        state: the state going into this step (ego motion and dt are taken relative to it).
        received: the roadside features to fuse, or None (the frame runs vehicle-only).
        system_error_offset: the dataset's (dx, dy) correction of this frame's infrastructure pose.
    """
    frame = CooperativeFrame(vehicle=vehicle, infrastructure=None, T_veh_from_inf=None, latency_s=0.0,
                             gt=ObjectLabels.empty("vehicle_lidar"))
    inputs = model.prepare(frame, state, with_gt=False)
    if received is None or not model.cfg.use_infrastructure:
        return inputs
    T_veh_from_inf = veh_from_inf(vehicle.T_world_from_lidar, received.T_world_from_inf, system_error_offset)
    f32 = dict(dtype=torch.float32, device=model.device)
    return replace(inputs, infrastructure_levels=[lv.to(model.device) for lv in received.levels],
                   T_inf_from_veh=torch.as_tensor(invert(T_veh_from_inf), **f32).reshape(1, 4, 4),
                   infrastructure_time_offset_s=torch.tensor([float(vehicle.timestamp - received.capture_time_s)],
                                                             **f32))


@torch.no_grad()
def roadside_shapes(model: LETVIC) -> list[tuple[int, int, int]] | None:
    """The (channels, rows, cols) of each map the model's roadside half produces (what the vehicle accepts);
    None for a LET-V model."""
    if not model.cfg.use_infrastructure:
        return None
    return [tuple(lv.shape[1:]) for lv in model.eval().roadside_features(torch.zeros(1, 4, device=model.device))]
