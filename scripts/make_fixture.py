#!/usr/bin/env python
"""Build the bundled SPD fixture ``tests/fixtures/spd_mini`` through :class:`letvic.data.spd_writer.SPDWriter`.

A hand-made intersection scene, deterministic (fixed seed) and small (< 1 MB):

- sequence "0000" (4 frames, train) and sequence "0001" (3 frames, val), 10 Hz; the infrastructure
  sweeps are taken 40 ms before the vehicle's;
- the vehicle drives along world +x (sequence 0000) or +y (0001) towards an infrastructure LiDAR
  mounted 6 m high at the intersection;
- five objects: a moving car, a moving truck, a pedestrian, a cyclist and a static traffic cone,
  with LiDAR points on their surfaces and a ground plane around each sensor; one object is only
  seen by the vehicle, one only by the infrastructure (cooperative ``from_side`` "veh" / "inf"),
  the others by both ("veh_inf");
- the second pair of sequence 0001 has no infrastructure frame (it is referenced by the
  cooperative data_info but missing on disk, as in the real set);
- a planted calibration error: the written ``virtuallidar_to_world`` of each sequence is off by
  ~1.2 m; the cooperative ``system_error_offset`` corrects 85 % of it, so that ``letvic inspect``
  reports a median box distance of ~1.2 m without the offset and ~0.2 m with it.

Every float goes through the fixed precision of :mod:`letvic.data.precision` (the points here, the
rest in :class:`SPDWriter`), so the output is the same on any CPU up to one rounding step in rare
values; ``tests/data/test_fixture.py`` compares it with the committed copy accordingly.

Usage: ``python scripts/make_fixture.py [--out tests/fixtures/spd_mini]``
"""

from __future__ import annotations

import argparse
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from letvic.data.precision import fixed_points
from letvic.data.spd_writer import SPDWriter
from letvic.data.structures import AgentFrame, AgentRole, CooperativePair, DatasetSplit, ObjectLabels, SequenceRecord
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import compose, invert, make_transform, rotation_z, transform_points

SEED = 20240601
T0_US = 1626155123881356  # first vehicle sweep, integer microseconds
DT_US = 100_000  # 10 Hz
INF_LAG_US = 40_000
VEHICLE_RANGE_M = 45.0  # an object is "seen" by a side within this distance of its sensor
INFRA_RANGE_M = 50.0
GROUND_POINTS = 1200
POINTS_PER_OBJECT = 120
#: T_novatel_from_lidar: the LiDAR is 0.8 m ahead of and 1.5 m above the NovAtel, yawed by 0.5 degrees
T_NOVATEL_FROM_LIDAR = make_transform(rotation_z(np.deg2rad(0.5)), [0.8, 0.0, 1.5])
NOVATEL_HEIGHT_M = 0.3


@dataclass(frozen=True)
class Actor:
    """An object moving at constant velocity on the ground (world frame)."""

    spd_type: str
    start: tuple[float, float]  # world x, y at the first vehicle sweep of the sequence
    velocity: tuple[float, float]  # world m/s
    size: tuple[float, float, float]  # l, w, h
    yaw: float  # world heading
    track: int


@dataclass(frozen=True)
class SequenceSpec:
    sequence_id: str
    infrastructure_sequence_id: str
    first_vehicle_id: int
    first_infrastructure_id: int
    num_frames: int
    vehicle_start: tuple[float, float]
    vehicle_heading: float
    vehicle_speed: float
    inf_position: tuple[float, float, float]
    inf_heading: float
    calib_error_world: tuple[float, float]  # metres added to the written virtuallidar_to_world
    actors: tuple[Actor, ...]
    drop_infrastructure: tuple[int, ...] = ()
    intersection: str = "yizhuang06"


SEQUENCES = (
    SequenceSpec(
        "0000", "0010", 0, 500, 4, vehicle_start=(0.0, 0.0), vehicle_heading=0.0, vehicle_speed=8.0,
        inf_position=(40.0, 8.0, 6.0), inf_heading=np.deg2rad(200.0), calib_error_world=(1.0, -0.7),
        actors=(
            Actor("Car", (20.0, 3.5), (9.0, 0.0), (4.6, 1.9, 1.6), 0.0, 1),
            Actor("Truck", (55.0, -3.5), (-7.0, 0.0), (8.5, 2.6, 3.2), np.pi, 2),
            Actor("Pedestrian", (35.0, 12.0), (0.0, -1.2), (0.6, 0.6, 1.75), -np.pi / 2, 3),
            Actor("Cyclist", (-12.0, -4.0), (4.0, 0.0), (1.8, 0.7, 1.6), 0.0, 4),  # behind the car: vehicle only
            Actor("TrafficCone", (70.0, 20.0), (0.0, 0.0), (0.4, 0.4, 0.7), 0.0, 5),  # infrastructure only
        ),
    ),
    SequenceSpec(
        "0001", "0011", 10, 510, 3, vehicle_start=(130.0, 60.0), vehicle_heading=np.pi / 2, vehicle_speed=6.0,
        inf_position=(125.0, 95.0, 6.0), inf_heading=np.deg2rad(-60.0), calib_error_world=(-0.6, 1.1),
        actors=(
            Actor("Van", (126.5, 75.0), (0.0, 7.0), (5.0, 2.0, 2.1), np.pi / 2, 1),
            Actor("Bus", (140.0, 95.0), (-6.0, 0.0), (11.5, 2.8, 3.3), np.pi, 2),
            Actor("Pedestrian", (118.0, 90.0), (1.0, 0.5), (0.6, 0.6, 1.7), 0.46, 3),
            Actor("Motorcyclist", (133.0, 130.0), (0.0, -5.0), (2.0, 0.8, 1.6), -np.pi / 2, 4),
        ),
        drop_infrastructure=(1,),
    ),
)


def _surface_points(rng: np.random.Generator, box: Boxes3D, n: int) -> np.ndarray:
    """(len(box) * n, 3) points on the vertical faces and the roof of each box, in the box's frame."""
    out = []
    for c, s, yaw in zip(box.center, box.size, box.yaw):
        local = rng.uniform(-0.5, 0.5, size=(n, 3))
        face = rng.integers(0, 3, n)  # 0: x face, 1: y face, 2: roof
        sign = rng.choice([-0.5, 0.5], n)
        for axis in range(2):
            local[face == axis, axis] = sign[face == axis]
        local[face == 2, 2] = 0.5
        local *= s
        out.append(transform_points(make_transform(rotation_z(yaw), c), local))
    return np.concatenate(out) if out else np.zeros((0, 3))


def _sweep(rng: np.random.Generator, T_world_from_lidar: np.ndarray, visible: Boxes3D, ground_radius: float) -> np.ndarray:
    """(N, 4) float32 points in the LiDAR frame: a ground disc (world z = 0) plus points on the boxes."""
    r = ground_radius * np.sqrt(rng.uniform(0.01, 1.0, GROUND_POINTS))
    a = rng.uniform(-np.pi, np.pi, GROUND_POINTS)
    origin = T_world_from_lidar[:3, 3]
    ground = np.stack([origin[0] + r * np.cos(a), origin[1] + r * np.sin(a), np.zeros(GROUND_POINTS)], 1)
    world = np.concatenate([ground, _surface_points(rng, visible, POINTS_PER_OBJECT)])
    xyz = transform_points(invert(T_world_from_lidar), world)
    intensity = np.concatenate([rng.integers(0, 40, GROUND_POINTS),
                                rng.integers(60, 255, len(world) - GROUND_POINTS)])
    return fixed_points(np.concatenate([xyz, intensity[:, None]], axis=1))  # the float32 cast, on the 1e-5 m grid


def _world_boxes(spec: SequenceSpec, t: float) -> Boxes3D:
    centers = [(a.start[0] + a.velocity[0] * t, a.start[1] + a.velocity[1] * t, a.size[2] / 2) for a in spec.actors]
    return Boxes3D(np.array(centers), np.array([a.size for a in spec.actors]),
                   np.array([a.yaw for a in spec.actors]), frame="world")


def build_sequence(spec: SequenceSpec, rng: np.random.Generator, t0_us: int) -> SequenceRecord:
    """The SequenceRecord of one hand-made sequence (see the module docstring)."""
    T_world_from_inf_true = make_transform(rotation_z(spec.inf_heading), spec.inf_position)
    err = np.array([*spec.calib_error_world, 0.0])
    T_world_from_inf_written = T_world_from_inf_true.copy()
    T_world_from_inf_written[:3, 3] += err
    types = [a.spd_type for a in spec.actors]
    vehicle_frames, inf_frames, pairs = [], [], []
    for k in range(spec.num_frames):
        tv_us = t0_us + k * DT_US
        ti_us = tv_us - INF_LAG_US
        tv, ti = (tv_us - t0_us) / 1e6, (ti_us - t0_us) / 1e6
        heading = np.array([np.cos(spec.vehicle_heading), np.sin(spec.vehicle_heading)])
        xy = np.array(spec.vehicle_start) + heading * spec.vehicle_speed * tv
        T_world_from_novatel = make_transform(rotation_z(spec.vehicle_heading), [xy[0], xy[1], NOVATEL_HEIGHT_M])
        T_world_from_lidar = compose(T_world_from_novatel, T_NOVATEL_FROM_LIDAR)

        boxes_v = _world_boxes(spec, tv)
        boxes_i = _world_boxes(spec, ti)
        seen_v = np.linalg.norm(boxes_v.center[:, :2] - T_world_from_lidar[:2, 3], axis=1) < VEHICLE_RANGE_M
        seen_i = np.linalg.norm(boxes_i.center[:, :2] - T_world_from_inf_true[:2, 3], axis=1) < INFRA_RANGE_M

        veh_tracks = np.array([f"{100 + a.track:06d}" for a in spec.actors], dtype=object)
        inf_tracks = np.array([f"{200 + a.track:06d}" for a in spec.actors], dtype=object)
        veh_boxes = boxes_v.transform(invert(T_world_from_lidar), "vehicle_lidar")
        veh_labels = ObjectLabels(veh_boxes, spd_type=types, track_id=veh_tracks,
                                  token=[f"v{spec.sequence_id}-{k}-{a.track}" for a in spec.actors]).select(seen_v)
        vid = f"{spec.first_vehicle_id + k:06d}"
        vehicle_frames.append(AgentFrame(
            AgentRole.VEHICLE, vid, spec.sequence_id, tv_us / 1e6,
            _sweep(rng, T_world_from_lidar, boxes_v.select(seen_v), VEHICLE_RANGE_M),
            T_world_from_novatel, T_NOVATEL_FROM_LIDAR, veh_labels, spec.intersection))

        iid = f"{spec.first_infrastructure_id + k:06d}"
        if k not in spec.drop_infrastructure:
            inf_labels = ObjectLabels(boxes_i.transform(invert(T_world_from_inf_true), "infrastructure_lidar"),
                                      spd_type=types, track_id=inf_tracks,
                                      token=[f"i{spec.sequence_id}-{k}-{a.track}" for a in spec.actors]).select(seen_i)
            # the sweep is taken in the true frame; only the written calibration is off
            points = _sweep(rng, T_world_from_inf_true, boxes_i.select(seen_i), INFRA_RANGE_M)
            inf_frames.append(AgentFrame(AgentRole.INFRASTRUCTURE, iid, spec.infrastructure_sequence_id, ti_us / 1e6,
                                         points, T_world_from_inf_written, labels=inf_labels,
                                         intersection_loc=spec.intersection))

        both = seen_v | seen_i
        side = np.where(seen_v & seen_i, "veh_inf", np.where(seen_v, "veh", "inf")).astype(object)
        coop = ObjectLabels(
            veh_boxes, spd_type=types, track_id=[f"{900 + a.track:06d}" for a in spec.actors],
            token=[f"c{spec.sequence_id}-{k}-{a.track}" for a in spec.actors], from_side=side,
            veh_track_id=np.where(seen_v, veh_tracks, "-1"), inf_track_id=np.where(seen_i, inf_tracks, "-1"),
        ).select(both)
        # system_error_offset corrects 85 % of the planted error, as seen in the vehicle frame
        err_vehicle = T_world_from_lidar[:3, :3].T @ err
        offset = (round(float(-0.85 * err_vehicle[0]), 3), round(float(-0.85 * err_vehicle[1]), 3))
        pairs.append(CooperativePair(vid, iid, offset, coop))
    return SequenceRecord(spec.sequence_id, spec.infrastructure_sequence_id, vehicle_frames, inf_frames, pairs)


def make_fixture(out: Path) -> None:
    """Write the fixture root to ``out`` (replacing an earlier fixture there)."""
    if out.exists():
        if not (out / "cooperative").is_dir() and any(out.iterdir()):
            raise SystemExit(f"{out} exists and does not look like an SPD root; refusing to replace it")
        shutil.rmtree(out)
    rng = np.random.default_rng(SEED)
    with SPDWriter(out, pcd_encoding="binary") as writer:
        for i, spec in enumerate(SEQUENCES):
            writer.add_sequence(build_sequence(spec, rng, T0_US + i * 60_000_000))
        writer.finish(DatasetSplit(train=["0000"], val=["0001"], test=[]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "tests/fixtures/spd_mini")
    args = parser.parse_args()
    make_fixture(args.out)
    size = sum(p.stat().st_size for p in args.out.rglob("*") if p.is_file())
    print(f"wrote {args.out} ({size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
