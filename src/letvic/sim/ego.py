"""The ego car: its route through the intersection and the chain ego body -> roof LiDAR -> world.

The ego (NovAtel) frame sits on the ground under the car's centre, x forward, z up. The roof LiDAR
is mounted ``height_m`` above it with a small per-sequence yaw (written exactly as
``lidar_to_novatel``). The written ``novatel_to_world`` may carry per-frame localisation noise.
"""

from __future__ import annotations

import numpy as np

from letvic.geometry.transforms import compose, make_transform, rotation_z
from letvic.sim.actors import EgoPlan, Traffic
from letvic.sim.world import Intersection


def plan_ego(rng: np.random.Generator, world: Intersection, speed_mps: tuple[float, float],
             start_m: tuple[float, float]) -> EgoPlan:
    """Draw the ego route: an approach direction and lane, a movement, a start before the stop line."""
    direction = int(rng.integers(4))
    options = world.paths_from(direction)
    straight = [i for i in options if world.paths[i].exit[0] == direction]
    turns = [i for i in options if world.paths[i].exit[0] != direction]
    pick = turns if (turns and rng.random() < 0.35) else straight
    path_index = int(pick[int(rng.integers(len(pick)))])
    path = world.paths[path_index]
    start = max(5.0, path.stop_s - float(rng.uniform(*start_m)))
    return EgoPlan(path_index, start, float(rng.uniform(*speed_mps)))


def lidar_mount(height_m: float, yaw_rad: float = 0.0, forward_m: float = 0.3) -> np.ndarray:
    """(4, 4) ``T_ego_from_lidar``: the roof LiDAR ``height_m`` above the ground frame of the ego car."""
    return make_transform(rotation_z(yaw_rad), [forward_m, 0.0, height_m])


def T_site_from_ego(traffic: Traffic, t: float) -> np.ndarray:
    """(4, 4) true ego (NovAtel) pose in the site frame at time ``t`` (seconds)."""
    xy, yaw, _ = traffic.ego_pose(t)
    return make_transform(rotation_z(yaw), [xy[0], xy[1], 0.0])


def localization_noise(rng: np.random.Generator, sigma_m: float, sigma_deg: float) -> np.ndarray:
    """(4, 4) small random rigid perturbation (ground-plane translation and yaw) of a pose."""
    z = rng.standard_normal(3)  # drawn even for zero sigmas: the random stream does not depend on them
    dx, dy = z[:2] * sigma_m
    return make_transform(rotation_z(np.deg2rad(z[2] * sigma_deg)), [dx, dy, 0.0])


def written_pose(T_true: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """The pose written to disk: the true pose perturbed in its own frame."""
    return compose(T_true, noise)
