"""Cooperative-consistent data augmentation of clips.

A global similarity transform A (rotation about z, optional mirror across the x axis, isotropic
scale) re-defines the vehicle LiDAR frame for a whole clip: ``v' = A v``. Everything expressed in the
vehicle frame moves with it - the vehicle points, the cooperative GT, the vehicle pose
(``T_world_from_lidar' = T_world_from_lidar A^-1``) and the cooperative link
(``T_veh'_from_inf = A T_veh_from_inf``) - while the infrastructure points stay in their own frame.
So the infrastructure still lines up with the (augmented) vehicle scene, and the ego motion between
frames stays consistent. One A per clip: the temporal history sees one coherent frame.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from letvic.data.structures import Clip, CooperativeFrame, ObjectLabels
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import compose, invert, rotation_z, transform_points


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of the per-clip global augmentation (all off: identity).

    Attributes:
        rotation_deg: the rotation about z is drawn uniformly from [-rotation_deg, rotation_deg].
        flip_prob: probability of mirroring across the x axis (y -> -y).
        scale_range: isotropic scale drawn uniformly from [low, high].
    """

    rotation_deg: float = 22.5
    flip_prob: float = 0.5
    scale_range: tuple[float, float] = (0.95, 1.05)

    @classmethod
    def off(cls) -> AugmentConfig:
        return cls(rotation_deg=0.0, flip_prob=0.0, scale_range=(1.0, 1.0))


def sample_transform(config: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    """Draw A (4, 4) = scale * mirror * rotation (a similarity transform, not necessarily rigid)."""
    yaw = np.deg2rad(rng.uniform(-config.rotation_deg, config.rotation_deg))
    mirror = np.diag([1.0, -1.0, 1.0]) if rng.uniform() < config.flip_prob else np.eye(3)
    scale = rng.uniform(*config.scale_range)
    A = np.eye(4)
    A[:3, :3] = scale * mirror @ rotation_z(yaw)
    return A


def transform_labels(labels: ObjectLabels, A: np.ndarray) -> ObjectLabels:
    """Labels moved by the similarity A: centre and velocity by A, sizes by its scale, yaw by its rotation."""
    scale = float(np.cbrt(abs(np.linalg.det(A[:3, :3]))))
    moved = labels.transform(A, labels.boxes.frame)
    b = moved.boxes
    return replace(moved, boxes=Boxes3D(b.center, b.size * scale, b.yaw, b.velocity, b.frame))


def augment_frame(frame: CooperativeFrame, A: np.ndarray) -> CooperativeFrame:
    """Re-express one cooperative frame in the vehicle frame ``v' = A v`` (see module docstring)."""
    veh = frame.vehicle
    vehicle = replace(
        veh,
        points=transform_points(A, veh.points),
        T_ego_from_lidar=compose(veh.T_ego_from_lidar, invert(A)),
        labels=transform_labels(veh.labels, A),
    )
    return replace(
        frame,
        vehicle=vehicle,
        T_veh_from_inf=None if frame.T_veh_from_inf is None else compose(A, frame.T_veh_from_inf),
        gt=transform_labels(frame.gt, A),
    )


def augment_clip(clip: Clip, config: AugmentConfig, rng: np.random.Generator) -> Clip:
    """Apply one random global transform to every frame of the clip."""
    A = sample_transform(config, rng)
    return Clip(clip.sequence_id, [augment_frame(f, A) for f in clip.frames])


