"""Shared builders for the data-layer tests: tiny synthetic cooperative sequences."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from letvic.data.structures import AgentFrame, AgentRole, CooperativePair, ObjectLabels, SequenceRecord
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import compose, invert, make_transform, rotation_z


@dataclass
class SceneSpec:
    """Parameters of a synthetic sequence: the vehicle drives along +x of the world at ``speed``."""

    sequence_id: str = "0001"
    infrastructure_sequence_id: str = "0101"
    first_vehicle_id: int = 0
    first_infrastructure_id: int = 1000
    num_frames: int = 4
    dt: float = 0.1
    t0: float = 1626155123.881356
    inf_lag: float = 0.03  # infrastructure sweeps are taken this much before the vehicle's
    speed: float = 5.0  # vehicle speed along world x
    object_speed: float = 2.0  # every object moves along world y
    num_points: int = 50
    offset: tuple[float, float] = (0.0, 0.0)
    drop_infrastructure: tuple[int, ...] = ()  # pair indices whose infrastructure frame is absent


def vehicle_pose(spec: SceneSpec, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(T_world_from_novatel, T_novatel_from_lidar) of vehicle frame k."""
    T_world_from_novatel = make_transform(rotation_z(0.3), [100.0 + spec.speed * k * spec.dt, 50.0, 2.0])
    T_novatel_from_lidar = make_transform(rotation_z(0.05), [0.5, 0.0, 1.5])
    return T_world_from_novatel, T_novatel_from_lidar


INF_POSE = make_transform(rotation_z(-1.0), [120.0, 40.0, 6.0])
OBJECT_START = np.array([[110.0, 52.0, 1.0], [125.0, 45.0, 1.0], [105.0, 60.0, 1.0]])
OBJECT_SIZE = np.array([[4.5, 1.9, 1.6], [0.6, 0.6, 1.7], [1.8, 0.7, 1.5]])
OBJECT_TYPES = ["Car", "Pedestrian", "Cyclist"]


def world_boxes(spec: SceneSpec, k: int) -> Boxes3D:
    t = k * spec.dt
    centers = OBJECT_START + np.array([0.0, spec.object_speed * t, 0.0])
    return Boxes3D(centers, OBJECT_SIZE, np.array([0.1, 1.0, -2.0]), frame="world")


def build_sequence(spec: SceneSpec | None = None) -> SequenceRecord:
    """A SequenceRecord with 3 objects seen by both sides, random points, exact poses."""
    spec = spec or SceneSpec()
    rng = np.random.default_rng(int(spec.sequence_id))
    vehicle_frames, inf_frames, pairs = [], [], []
    for k in range(spec.num_frames):
        T_w_n, T_n_l = vehicle_pose(spec, k)
        boxes = world_boxes(spec, k)
        track = np.array([f"{i + 1:06d}" for i in range(3)], dtype=object)
        veh_labels = ObjectLabels(
            boxes.transform(invert(compose(T_w_n, T_n_l)), "vehicle_lidar"),
            spd_type=OBJECT_TYPES, track_id=track, token=[f"veh-{k}-{i}" for i in range(3)],
        )
        pts = rng.uniform(-20, 20, size=(spec.num_points, 4)).astype(np.float32)
        pts[:, 3] = rng.integers(0, 255, spec.num_points)
        vid = f"{spec.first_vehicle_id + k:06d}"
        vehicle_frames.append(AgentFrame(AgentRole.VEHICLE, vid, spec.sequence_id, spec.t0 + k * spec.dt, pts,
                                         T_w_n, T_n_l, veh_labels, "yizhuang06"))
        iid = f"{spec.first_infrastructure_id + k:06d}"
        inf_track = np.array([f"{i + 501:06d}" for i in range(3)], dtype=object)
        if k not in spec.drop_infrastructure:
            inf_labels = ObjectLabels(boxes.transform(invert(INF_POSE), "infrastructure_lidar"),
                                      spd_type=OBJECT_TYPES, track_id=inf_track,
                                      token=[f"inf-{k}-{i}" for i in range(3)])
            inf_frames.append(AgentFrame(AgentRole.INFRASTRUCTURE, iid, spec.infrastructure_sequence_id,
                                         spec.t0 + k * spec.dt - spec.inf_lag, pts[::-1].copy(), INF_POSE,
                                         labels=inf_labels, intersection_loc="yizhuang06"))
        coop = ObjectLabels(
            veh_labels.boxes, spd_type=OBJECT_TYPES, track_id=[f"{i + 901:06d}" for i in range(3)],
            token=[f"coop-{k}-{i}" for i in range(3)], from_side=["veh_inf"] * 3,
            veh_track_id=track, inf_track_id=inf_track,
        )
        pairs.append(CooperativePair(vid, iid, spec.offset, coop))
    return SequenceRecord(spec.sequence_id, spec.infrastructure_sequence_id, vehicle_frames, inf_frames, pairs)


class SceneKit:
    """The builders above, handed to tests through the ``scene`` fixture (conftest is not importable)."""

    Spec = SceneSpec
    build = staticmethod(build_sequence)
    vehicle_pose = staticmethod(vehicle_pose)
    world_boxes = staticmethod(world_boxes)
    INF_POSE = INF_POSE


@pytest.fixture
def scene() -> type[SceneKit]:
    return SceneKit
