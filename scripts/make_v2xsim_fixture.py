#!/usr/bin/env python
"""Build the bundled V2X-Sim 2.0 fixture ``tests/fixtures/v2xsim_mini`` from the format description.

The layout of a V2X-Sim 2.0 root (RESEARCH section 4.1; nuScenes tables, ``LIDAR_TOP_id_k``
channels, 5-float ``.pcd.bin`` sweeps), made by hand, deterministic and small:

- table folder ``v2.0-mini/`` with all thirteen nuScenes tables and a blank map mask PNG under
  ``maps/`` (so that nuscenes-devkit opens it too), sweeps under ``sweeps/LIDAR_TOP_id_{0,1}/scene_<N>_<frame>.pcd.bin``;
- two agents: id_0 the roadside unit (a static pole, LiDAR 5.6 m above its ego frame, its x axis
  150 degrees from world +x, facing the oncoming vehicle) and id_1 the ego vehicle (along world +x at 8 m/s,
  LiDAR 1.8 m up and yawed 1 degree on its mount);
- scene_1 (4 samples, LET-VIC train) and scene_5 (3 samples, val), 5 Hz key frames with V2X-Sim's
  raw key-frame-counter timestamps;
- seven objects per scene: a car ahead of the vehicle and in the roadside's view ("veh_inf"), a
  pedestrian seen by the roadside only ("inf"), a motorcycle ahead of the vehicle only ("veh"), a
  truck behind the vehicle outside both views (not GT), a barrier (unmapped) and a bicycle with a
  zero width (both dropped and counted), a traffic cone seen by both, with points on their surfaces and a ground ring;
- scene_5's second sample has no roadside sweep record, scene_1's last roadside sweep file is
  missing on disk: both give vehicle-only frames.

Floats go through :mod:`letvic.data.precision` (lengths 1e-6 m, quaternions 1e-10, points on the
1e-5 grid), so the output is the same on any CPU up to a rounding step in rare values;
``tests/data/test_v2xsim_fixture.py`` compares it with the committed copy within tolerances.

Usage: ``python scripts/make_v2xsim_fixture.py [--out tests/fixtures/v2xsim_mini]``
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from letvic.data.lidar_bin import write_lidar_bin
from letvic.data.precision import LENGTH_DECIMALS, UNIT_DECIMALS, fixed_list
from letvic.data.quaternion import quaternion_from_rotation
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import compose, invert, make_transform, rotation_z, transform_points

SEED = 20240622
VERSION = "v2.0-mini"
VEHICLE_SPEED = 8.0  # m/s along world +x
DT = 0.2  # key frames, 5 Hz
RSU_POSITION = (40.0, 12.0)  # world x, y of the roadside pole
RSU_YAW = np.deg2rad(-150.0)  # its LiDAR x axis points back along the road towards the vehicle
T_EGO_FROM_LIDAR_VEH = make_transform(rotation_z(np.deg2rad(1.0)), [0.2, 0.0, 1.8])
T_EGO_FROM_LIDAR_RSU = make_transform(np.eye(3), [0.0, 0.0, 5.6])
CATEGORIES = ("vehicle.car", "vehicle.truck", "human.pedestrian.adult", "vehicle.motorcycle", "vehicle.bicycle",
              "movable_object.barrier", "movable_object.trafficcone", "vehicle.emergency.police")
POINTS_PER_OBJECT = 80
GROUND_POINTS = 600


@dataclass(frozen=True)
class Actor:
    category: str
    start: tuple[float, float]  # world x, y at the scene's first sample
    velocity: tuple[float, float]
    size_wlh: tuple[float, float, float]  # nuScenes order
    yaw: float


@dataclass(frozen=True)
class SceneSpec:
    number: int
    first_counter: int  # raw key-frame timestamp of the first sample
    num_samples: int
    vehicle_start: tuple[float, float]
    no_rsu_record: tuple[int, ...] = ()  # sample positions without a roadside sample_data record
    no_rsu_file: tuple[int, ...] = ()  # positions whose roadside sweep file is not written


ACTORS = (
    Actor("vehicle.car", (22.0, 1.5), (6.0, 0.0), (1.9, 4.6, 1.5), 0.0),           # ahead, both views
    Actor("human.pedestrian.adult", (-5.0, -4.0), (0.0, -1.2), (0.7, 0.6, 1.8), -1.57),  # behind: roadside only
    Actor("vehicle.motorcycle", (35.0, -20.0), (7.0, 0.0), (0.9, 2.1, 1.4), 0.0),  # vehicle only
    Actor("vehicle.truck", (-18.0, -2.0), (5.0, 0.0), (2.5, 8.0, 3.2), 0.0),       # behind: not GT
    Actor("movable_object.barrier", (15.0, 5.0), (0.0, 0.0), (2.0, 0.4, 1.0), 1.57),  # unmapped
    Actor("vehicle.bicycle", (18.0, -3.0), (3.0, 0.0), (0.0, 1.7, 1.3), 0.0),     # zero width: dropped
    Actor("movable_object.trafficcone", (28.0, -3.5), (0.0, 0.0), (0.4, 0.4, 0.7), 0.0),  # static, both views
)
SCENES = (SceneSpec(1, 12, 4, (0.0, 0.0), no_rsu_file=(3,)), SceneSpec(5, 40, 3, (4.0, 0.5), no_rsu_record=(1,)))


def token(*parts) -> str:
    """A deterministic 32-hex-digit token (the nuScenes token format)."""
    return hashlib.md5(":".join(str(p) for p in parts).encode()).hexdigest()


def pose_record(T: np.ndarray) -> dict:
    return {"translation": fixed_list(T[:3, 3], LENGTH_DECIMALS),
            "rotation": fixed_list(quaternion_from_rotation(T[:3, :3]), UNIT_DECIMALS)}


def actor_box(actor: Actor, t: float) -> Boxes3D:
    w, l, h = actor.size_wlh
    x, y = actor.start[0] + actor.velocity[0] * t, actor.start[1] + actor.velocity[1] * t
    return Boxes3D([[x, y, h / 2]], [[l, w, h]], [actor.yaw], frame="world")


def sweep_points(rng: np.random.Generator, T_world_from_lidar: np.ndarray, boxes: list[Boxes3D]) -> np.ndarray:
    """(N, 4) points in the LiDAR frame: a ground ring and points on the surface of boxes within 60 m."""
    r = rng.uniform(3.0, 60.0, GROUND_POINTS)
    a = rng.uniform(-np.pi, np.pi, GROUND_POINTS)
    origin = T_world_from_lidar[:3, 3]
    ground = np.stack([origin[0] + r * np.cos(a), origin[1] + r * np.sin(a), np.zeros_like(r)], 1)
    parts = [ground]
    for b in boxes:
        if len(b) == 0 or b.size[0].min() <= 0 or np.linalg.norm(b.center[0, :2] - origin[:2]) > 60.0:
            continue
        u = rng.uniform(-0.5, 0.5, (POINTS_PER_OBJECT, 3))
        u[np.arange(POINTS_PER_OBJECT), rng.integers(0, 2, POINTS_PER_OBJECT)] = rng.choice([-0.5, 0.5],
                                                                                            POINTS_PER_OBJECT)
        local = u * b.size[0]
        c, s = np.cos(b.yaw[0]), np.sin(b.yaw[0])
        parts.append(np.stack([local[:, 0] * c - local[:, 1] * s, local[:, 0] * s + local[:, 1] * c, local[:, 2]], 1)
                     + b.center[0])
    world = np.concatenate(parts)
    xyz = transform_points(invert(T_world_from_lidar), world)
    return np.concatenate([xyz, rng.uniform(0.0, 1.0, (len(xyz), 1))], axis=1)


def write_blank_png(path: Path, size: int = 8) -> None:
    """A black ``size`` x ``size`` grey-scale PNG (the devkit opens every map mask): stored, not deflated,
    so that its bytes do not depend on the zlib build."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    rows = b"".join(b"\x00" + bytes(size) for _ in range(size))  # filter byte 0, then the row
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", size, size, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(rows, 0)) + chunk(b"IEND", b""))


def make_fixture(out: Path) -> Path:
    out = Path(out)
    if out.exists():
        shutil.rmtree(out)
    rng = np.random.default_rng(SEED)
    t: dict[str, list] = {k: [] for k in ("scene", "sample", "sample_data", "ego_pose", "calibrated_sensor", "sensor",
                                          "sample_annotation", "instance", "category", "attribute", "visibility",
                                          "log", "map")}
    t["category"] = [{"token": token("category", c), "name": c, "description": c.replace(".", " "), "index": i}
                     for i, c in enumerate(CATEGORIES)]
    t["visibility"] = [{"token": str(v), "level": lvl, "description": f"visibility of whole object is {lvl}"}
                       for v, lvl in zip(range(1, 5), ("v0-40", "v40-60", "v60-80", "v80-100"))]
    for agent in (0, 1):
        t["sensor"].append({"token": token("sensor", agent), "channel": f"LIDAR_TOP_id_{agent}", "modality": "lidar"})
    T_world_from_rsu_ego = make_transform(rotation_z(RSU_YAW), [*RSU_POSITION, 0.0])
    for spec in SCENES:
        name = f"scene_{spec.number}"
        log = token("log", name)
        t["log"].append({"token": log, "logfile": "", "vehicle": "", "date_captured": "2022-03-01",
                         "location": "Town05"})
        calib = {a: token("calibrated_sensor", name, a) for a in (0, 1)}
        for a, T in ((0, T_EGO_FROM_LIDAR_RSU), (1, T_EGO_FROM_LIDAR_VEH)):
            t["calibrated_sensor"].append({"token": calib[a], "sensor_token": token("sensor", a), **pose_record(T),
                                           "camera_intrinsic": []})
        samples = [token("sample", name, k) for k in range(spec.num_samples)]
        instances = [token("instance", name, i) for i in range(len(ACTORS))]
        prev_sd = {0: "", 1: ""}
        for k, sample in enumerate(samples):
            stamp = spec.first_counter + k
            t["sample"].append({"token": sample, "timestamp": stamp, "prev": samples[k - 1] if k else "",
                                "next": samples[k + 1] if k + 1 < len(samples) else "", "scene_token": token("scene", name)})
            boxes = [actor_box(a, k * DT) for a in ACTORS]
            T_world_from_veh_ego = make_transform(np.eye(3), [spec.vehicle_start[0] + VEHICLE_SPEED * k * DT,
                                                              spec.vehicle_start[1], 0.0])
            for agent, T_ego, T_mount in ((0, T_world_from_rsu_ego, T_EGO_FROM_LIDAR_RSU),
                                          (1, T_world_from_veh_ego, T_EGO_FROM_LIDAR_VEH)):
                if agent == 0 and k in spec.no_rsu_record:
                    continue
                sd = token("sample_data", name, k, agent)
                filename = f"sweeps/LIDAR_TOP_id_{agent}/{name}_{stamp:06d}.pcd.bin"
                t["ego_pose"].append({"token": token("ego_pose", name, k, agent), "timestamp": stamp,
                                      **pose_record(T_ego)})
                t["sample_data"].append({
                    "token": sd, "sample_token": sample, "ego_pose_token": token("ego_pose", name, k, agent),
                    "calibrated_sensor_token": calib[agent], "timestamp": stamp, "fileformat": "pcd",
                    "is_key_frame": True, "height": 0, "width": 0, "filename": filename, "prev": prev_sd[agent],
                    "next": ""})
                if prev_sd[agent]:
                    next(r for r in t["sample_data"] if r["token"] == prev_sd[agent])["next"] = sd
                prev_sd[agent] = sd
                points = sweep_points(rng, compose(T_ego, T_mount), boxes)
                if not (agent == 0 and k in spec.no_rsu_file):
                    write_lidar_bin(out / filename, points, ring=rng.integers(0, 32, len(points)))
            for i, (actor, box) in enumerate(zip(ACTORS, boxes)):
                w, l, h = actor.size_wlh
                t["sample_annotation"].append({
                    "token": token("sample_annotation", name, k, i), "sample_token": sample,
                    "instance_token": instances[i], "visibility_token": "4", "attribute_tokens": [],
                    "translation": fixed_list(box.center[0], LENGTH_DECIMALS),
                    "size": fixed_list([w, l, h], LENGTH_DECIMALS),
                    "rotation": fixed_list(quaternion_from_rotation(rotation_z(actor.yaw)), UNIT_DECIMALS),
                    "prev": token("sample_annotation", name, k - 1, i) if k else "",
                    "next": token("sample_annotation", name, k + 1, i) if k + 1 < len(samples) else "",
                    "num_lidar_pts": POINTS_PER_OBJECT, "num_radar_pts": 0})
        for i, actor in enumerate(ACTORS):
            t["instance"].append({"token": instances[i], "category_token": token("category", actor.category),
                                  "nbr_annotations": len(samples),
                                  "first_annotation_token": token("sample_annotation", name, 0, i),
                                  "last_annotation_token": token("sample_annotation", name, len(samples) - 1, i)})
        t["scene"].append({"token": token("scene", name), "log_token": log, "nbr_samples": len(samples),
                           "first_sample_token": samples[0], "last_sample_token": samples[-1], "name": name,
                           "description": f"CARLA Town05, {len(samples)} key frames"})
    t["map"] = [{"token": token("map", "Town05"), "log_tokens": [r["token"] for r in t["log"]],
                 "category": "semantic_prior", "filename": f"maps/{token('map', 'Town05')}.png"}]
    write_blank_png(out / t["map"][0]["filename"])
    folder = out / VERSION
    folder.mkdir(parents=True, exist_ok=True)
    for name, rows in t.items():
        (folder / f"{name}.json").write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "tests/fixtures/v2xsim_mini"))
    print(f"wrote {make_fixture(Path(p.parse_args().out))}")


if __name__ == "__main__":
    main()
