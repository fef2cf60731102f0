"""3-D boxes: a batch of N oriented boxes that knows which frame it is expressed in."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from letvic.geometry.transforms import wrap_angle


@dataclass(frozen=True)
class Boxes3D:
    """N oriented 3-D boxes in one coordinate frame.

    Attributes:
        center: (N, 3) float64 box centres x, y, z in metres (the geometric centre, as SPD labels).
        size: (N, 3) float64 (l, w, h) in metres; l is along the heading.
        yaw: (N,) float64 heading about +z in radians, wrapped to [-pi, pi).
        velocity: (N, 2) float64 ground-plane velocity vx, vy in m/s, in the same frame.
        frame: name of the frame the boxes are expressed in (e.g. "vehicle_lidar", "world").
    """

    center: np.ndarray
    size: np.ndarray
    yaw: np.ndarray
    velocity: np.ndarray = field(default=None)  # type: ignore[assignment]
    frame: str = "vehicle_lidar"

    def __post_init__(self) -> None:
        center = np.asarray(self.center, dtype=np.float64).reshape(-1, 3)
        n = center.shape[0]
        size = np.asarray(self.size, dtype=np.float64).reshape(-1, 3)
        yaw = np.asarray(self.yaw, dtype=np.float64).reshape(-1)
        vel = (
            np.zeros((n, 2))
            if self.velocity is None
            else np.asarray(self.velocity, dtype=np.float64).reshape(-1, 2)
        )
        if not (size.shape[0] == yaw.shape[0] == vel.shape[0] == n):
            raise ValueError(
                f"Boxes3D fields disagree on N: center {center.shape}, size {size.shape}, "
                f"yaw {yaw.shape}, velocity {vel.shape}"
            )
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "size", size)
        object.__setattr__(self, "yaw", np.asarray(wrap_angle(yaw), dtype=np.float64).reshape(-1))
        object.__setattr__(self, "velocity", vel)

    @classmethod
    def empty(cls, frame: str = "vehicle_lidar") -> Boxes3D:
        return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 2)), frame)

    @classmethod
    def concatenate(cls, parts: list[Boxes3D], frame: str | None = None) -> Boxes3D:
        """Stack boxes of the same frame; ``frame`` names the result when ``parts`` is empty."""
        if not parts:
            return cls.empty(frame or "vehicle_lidar")
        frames = {p.frame for p in parts}
        if len(frames) != 1:
            raise ValueError(f"cannot concatenate boxes from different frames {sorted(frames)}")
        return cls(
            np.concatenate([p.center for p in parts]),
            np.concatenate([p.size for p in parts]),
            np.concatenate([p.yaw for p in parts]),
            np.concatenate([p.velocity for p in parts]),
            parts[0].frame,
        )

    def __len__(self) -> int:
        return self.center.shape[0]

    def select(self, index: np.ndarray) -> Boxes3D:
        """Subset by boolean mask or integer indices."""
        return Boxes3D(self.center[index], self.size[index], self.yaw[index], self.velocity[index], self.frame)

    def transform(self, T_dst_from_src: np.ndarray, dst_frame: str) -> Boxes3D:
        """Express the boxes in another frame.

        The centre is moved as a point; heading and velocity are rotated as ground-plane vectors
        (the rotated heading vector is projected back onto the destination's xy plane).

        Args:
            T_dst_from_src: (4, 4) transform from ``self.frame`` to ``dst_frame``.
            dst_frame: name of the destination frame.
        """
        T = np.asarray(T_dst_from_src, dtype=np.float64)
        R = T[:3, :3]
        center = self.center @ R.T + T[:3, 3]
        heading = np.stack([np.cos(self.yaw), np.sin(self.yaw), np.zeros_like(self.yaw)], axis=1) @ R.T
        yaw = np.arctan2(heading[:, 1], heading[:, 0])
        vel3 = np.concatenate([self.velocity, np.zeros((len(self), 1))], axis=1) @ R.T
        return Boxes3D(center, self.size.copy(), yaw, vel3[:, :2], dst_frame)

    def corners_bev(self) -> np.ndarray:
        """(N, 4, 2) ground-plane corners, counter-clockwise starting front-left."""
        l, w = self.size[:, 0] / 2, self.size[:, 1] / 2
        local = np.stack([np.stack([l, w], -1), np.stack([-l, w], -1), np.stack([-l, -w], -1), np.stack([l, -w], -1)], 1)
        c, s = np.cos(self.yaw)[:, None], np.sin(self.yaw)[:, None]
        x = local[..., 0] * c - local[..., 1] * s + self.center[:, None, 0]
        y = local[..., 0] * s + local[..., 1] * c + self.center[:, None, 1]
        return np.stack([x, y], axis=-1)

    def contains_points(self, points: np.ndarray) -> np.ndarray:
        """(N, P) bool: whether each of P points (P, >=3) lies inside each box (closed)."""
        pts = np.asarray(points, dtype=np.float64)[:, :3]
        d = pts[None, :, :] - self.center[:, None, :]
        c, s = np.cos(self.yaw)[:, None], np.sin(self.yaw)[:, None]
        lx = d[..., 0] * c + d[..., 1] * s
        ly = -d[..., 0] * s + d[..., 1] * c
        half = self.size[:, None, :] / 2
        return (np.abs(lx) <= half[..., 0]) & (np.abs(ly) <= half[..., 1]) & (np.abs(d[..., 2]) <= half[..., 2])
