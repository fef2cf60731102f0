"""Scenario builders for the evaluation tests.

Objects are placed in the "scene frame" = the ego NovAtel frame at frame 0 of the sequence; the ego
drives along the scene x axis at ``ego_speed`` m per frame; the LiDAR is mounted 1.5 m ahead of the
NovAtel origin, slightly rotated; the scene frame sits at an arbitrary world pose. GT boxes are
written in the vehicle LiDAR frame (as the SPD reader gives them) and predictions are perturbed
*copies* of them, never the same arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from letvic.data.structures import AgentFrame, AgentRole, CooperativeFrame, ObjectLabels
from letvic.eval.results import FramePredictions
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import compose, invert, make_transform, rotation_z

SIZES = {"car": (4.5, 1.9, 1.6), "pedestrian": (0.6, 0.6, 1.7), "bicycle": (1.8, 0.6, 1.5), "traffic_cone": (0.4, 0.4, 0.7)}
T_WORLD_FROM_SCENE = make_transform(rotation_z(0.7), [4321.0, -1234.0, 15.0])
T_EGO_FROM_LIDAR = make_transform(rotation_z(0.02), [1.5, 0.0, 1.9])
DT = 0.1


@dataclass
class Track:
    """One GT object: class and scene-frame (x, y) per frame index where it is labelled."""

    track_id: str
    class_name: str
    positions: dict[int, tuple[float, float]]
    yaw: float = 0.0


@dataclass
class Scene:
    sequence_id: str
    n_frames: int
    tracks: list[Track]
    ego_speed: float = 0.0
    frame_offset: int = 0
    t0: float = 1626155123.0
    frames: list[CooperativeFrame] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.frames = [self._frame(k) for k in range(self.n_frames)]

    def frame_id(self, k: int) -> str:
        return f"{self.frame_offset + k:06d}"

    def T_world_from_ego(self, k: int) -> np.ndarray:
        return compose(T_WORLD_FROM_SCENE, make_transform(np.eye(3), [self.ego_speed * k, 0.0, 0.0]))

    def _frame(self, k: int) -> CooperativeFrame:
        T_world_from_ego = self.T_world_from_ego(k)
        T_lidar_from_scene = invert(compose(T_world_from_ego, T_EGO_FROM_LIDAR)) @ T_WORLD_FROM_SCENE
        rows = [(t, t.positions[k]) for t in self.tracks if k in t.positions]
        scene_boxes = Boxes3D(
            np.array([[x, y, 0.8] for _, (x, y) in rows]).reshape(-1, 3),
            np.array([SIZES[t.class_name] for t, _ in rows]).reshape(-1, 3),
            np.array([t.yaw for t, _ in rows]),
            frame="scene",
        )
        gt = ObjectLabels(
            boxes=scene_boxes.transform(T_lidar_from_scene, "vehicle_lidar"),
            class_name=[t.class_name for t, _ in rows],
            track_id=[t.track_id for t, _ in rows],
        )
        vehicle = AgentFrame(
            role=AgentRole.VEHICLE, frame_id=self.frame_id(k), sequence_id=self.sequence_id,
            timestamp=self.t0 + DT * k, points=np.zeros((0, 4), np.float32),
            T_world_from_ego=T_world_from_ego, T_ego_from_lidar=T_EGO_FROM_LIDAR,
        )
        return CooperativeFrame(vehicle=vehicle, infrastructure=None, T_veh_from_inf=None, latency_s=0.0, gt=gt)

    def scene_to_world(self, xy) -> np.ndarray:
        return (T_WORLD_FROM_SCENE @ np.array([xy[0], xy[1], 0.8, 1.0]))[:3]


def predict(
    scene: Scene,
    noise: float = 0.01,
    score: float | dict[str, float] = 0.8,
    rename: dict[tuple[int, str], str] | None = None,
    drop: set[tuple[int, str]] = frozenset(),
    extra: dict[int, list[tuple[str, str, tuple[float, float], float]]] | None = None,
    seed: int = 0,
) -> list[FramePredictions]:
    """Perturbed copies of the GT as predictions.

    Args:
        noise: std of the Gaussian centre perturbation (metres).
        score: one score, or per GT track id.
        rename: (frame index, GT track id) -> predicted track id (default "p" + GT id).
        drop: (frame index, GT track id) pairs not predicted.
        extra: frame index -> extra boxes (track id, class, scene (x, y), score), e.g. false positives.
    """
    rng = np.random.default_rng(seed)
    rename = rename or {}
    extra = extra or {}
    out = []
    for k, cf in enumerate(scene.frames):
        gt = cf.gt
        keep = np.array([(k, t) not in drop for t in gt.track_id], dtype=bool)
        center = np.array(gt.boxes.center[keep], copy=True) + rng.normal(0.0, noise, (int(keep.sum()), 3))
        size = np.array(gt.boxes.size[keep], copy=True)
        yaw = np.array(gt.boxes.yaw[keep], copy=True)
        ids = [rename.get((k, t), "p" + t) for t in gt.track_id[keep]]
        names = [str(c) for c in gt.class_name[keep]]
        scores = [score[t] if isinstance(score, dict) else score for t in gt.track_id[keep]]
        T_world_from_lidar = cf.vehicle.T_world_from_lidar
        if k in extra:
            T_lidar_from_scene = invert(T_world_from_lidar) @ T_WORLD_FROM_SCENE
            for tid, cls, (x, y), s in extra[k]:
                p = (T_lidar_from_scene @ np.array([x, y, 0.8, 1.0]))[:3]
                center = np.vstack([center, p])
                size = np.vstack([size, SIZES[cls]])
                yaw = np.append(yaw, 0.0)
                ids.append(tid)
                names.append(cls)
                scores.append(s)
        out.append(FramePredictions(
            frame_id=cf.frame_id, boxes=Boxes3D(center, size, yaw, frame="vehicle_lidar"), class_name=names,
            score=scores, track_id=ids, T_world_from_lidar=T_world_from_lidar.copy(),
        ))
    return out


def straight(x0: float, y0: float, vx: float, vy: float, frames: range) -> dict[int, tuple[float, float]]:
    """Scene positions of an object moving at (vx, vy) metres per frame."""
    return {k: (x0 + vx * k, y0 + vy * k) for k in frames}


@pytest.fixture
def scenes():
    """The builders, as a namespace: ``scenes.Scene``, ``scenes.Track``, ``scenes.predict``, ..."""

    class _NS:
        pass

    ns = _NS()
    ns.Scene, ns.Track, ns.predict, ns.straight = Scene, Track, predict, straight
    ns.T_EGO_FROM_LIDAR = T_EGO_FROM_LIDAR
    return ns
