"""Top level of the simulator: draw each sequence, cast both sensors, label, stream into SPDWriter.

``simulate(out_dir, config)`` writes a complete V2X-Seq-SPD root (vehicle-side, infrastructure-side,
cooperative, split file) and returns a ``SimSummary``. Sequences are produced one at a time
(``simulate_sequence``), so memory stays bounded by one sequence. Each sequence has its own random
generator derived from (seed, sequence index): the dataset is a function of the config and the seed.

Timing: vehicle sweeps at t_v = 0.1 s + k / rate; the infrastructure sweep paired with vehicle frame k
is taken at t_i = t_v - phase, with a per-sequence phase in [0, infra_phase_max_s].
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from letvic.data.precision import fixed_points
from letvic.data.structures import AgentFrame, AgentRole, CooperativePair, DatasetSplit, SequenceRecord
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import compose, invert, make_transform, rotation_z, transform_points
from letvic.sim.actors import Snapshot, Traffic, simulate_traffic
from letvic.sim.config import SimConfig
from letvic.sim.ego import T_site_from_ego, lidar_mount, localization_noise, plan_ego, written_pose
from letvic.sim.labels import (CalibrationError, TrackIdBook, cooperative_labels, side_labels,
                               system_error_offset)
from letvic.sim.lidar import RayGrid, Sweep, cast
from letvic.sim.world import Intersection, build_intersection

#: base of the written timestamps (seconds since the epoch, like SPD's 2021 recordings)
BASE_TIMESTAMP_S = 1626155000.0
#: infrastructure frame ids start here so that they never coincide with vehicle ids
INFRA_FRAME_ID_BASE = 10000
INFRA_SEQUENCE_ID_BASE = 5000
#: file written at the dataset root with the simulator config and the summary figures
PROVENANCE_FILE = "letvic_simulation.json"
#: a frame pair "has cooperation" when the infrastructure labels an object this close to the ego (metres)
COOPERATION_RADIUS_M = 51.2


@dataclass
class SequenceTruth:
    """What the simulator knows about a sequence beyond what it writes (for tests and diagnostics).

    Attributes:
        infra_phase_s: t_v - t_i of every pair (seconds).
        dropped_infrastructure_frames: ids of the infrastructure frames not written (``infra_drop_rate``).
        calibration_error: the planted error of virtuallidar_to_world.
        T_world_from_inf_true: (4, 4) the true infrastructure virtual-LiDAR pose.
        T_world_from_veh_lidar_true: (K, 4, 4) true vehicle LiDAR poses per frame.
        world: the intersection; traffic: the integrated motion.
    """

    infra_phase_s: float
    dropped_infrastructure_frames: list[str]
    calibration_error: CalibrationError
    T_world_from_inf_true: np.ndarray
    T_world_from_veh_lidar_true: np.ndarray
    world: Intersection
    traffic: Traffic


@dataclass
class SimulatedSequence:
    """One simulated sequence: the record for the writer, the truth, and per-frame statistics.

    Attributes:
        vehicle_points, infrastructure_points, cooperative_objects: per frame pair.
        from_side_counts: cooperative labels per from_side value over the sequence.
        cooperative_frames: per frame pair, whether the infrastructure labelled at least one
            cooperative object within ``COOPERATION_RADIUS_M`` of the ego LiDAR.
    """

    record: SequenceRecord
    truth: SequenceTruth
    vehicle_points: list[int]
    infrastructure_points: list[int]
    cooperative_objects: list[int]
    from_side_counts: dict[str, int]
    cooperative_frames: list[bool]


@dataclass
class SimSummary:
    """Closing statistics of a simulation run.

    Attributes:
        root: the written dataset root.
        sequences, frames: number of sequences and cooperative frame pairs.
        split: the split written.
        objects_per_frame: mean cooperative labels per frame.
        vehicle_points_per_frame, infrastructure_points_per_frame: mean points per sweep.
        share_only_infrastructure: share of cooperative labels seen only by the infrastructure.
        share_only_vehicle: share seen only by the vehicle.
        share_both: share seen by both.
        share_cooperative_frames: share of frame pairs in which the infrastructure labels at least one
            object within 51.2 m of the ego LiDAR (frames where cooperation can help).
        seconds: wall time of the run; pairs_per_second: frames / seconds.
    """

    root: Path
    sequences: int
    frames: int
    split: DatasetSplit
    objects_per_frame: float
    vehicle_points_per_frame: float
    infrastructure_points_per_frame: float
    share_only_infrastructure: float
    share_only_vehicle: float
    share_both: float
    share_cooperative_frames: float
    seconds: float

    @property
    def pairs_per_second(self) -> float:
        return self.frames / max(self.seconds, 1e-9)

    def format(self) -> str:
        """A human-readable multi-line summary."""
        return "\n".join([
            f"wrote {self.root}: {self.sequences} sequences, {self.frames} frame pairs "
            f"(train/val/test sequences {len(self.split.train)}/{len(self.split.val)}/{len(self.split.test)})",
            f"  objects per frame (cooperative GT): {self.objects_per_frame:.1f}",
            f"  points per frame: vehicle {self.vehicle_points_per_frame:.0f}, "
            f"infrastructure {self.infrastructure_points_per_frame:.0f}",
            f"  cooperative GT seen only by infrastructure: {100 * self.share_only_infrastructure:.1f} %, "
            f"only by vehicle: {100 * self.share_only_vehicle:.1f} %, by both: {100 * self.share_both:.1f} %",
            f"  frame pairs with infrastructure labels within {COOPERATION_RADIUS_M:.1f} m of the ego: "
            f"{100 * self.share_cooperative_frames:.1f} %",
            f"  {self.seconds:.1f} s, {self.pairs_per_second:.1f} frame pairs / s",
        ])


def _site_boxes(snap: Snapshot) -> Boxes3D:
    return Boxes3D(snap.center, snap.size, snap.yaw, snap.velocity, "site")


def _cast_in(grid: RayGrid, T_level_from_site: np.ndarray, boxes: Boxes3D, reflectivity: np.ndarray,
             world: Intersection, rng: np.random.Generator) -> tuple[Sweep, Boxes3D]:
    """Cast one sensor whose level frame is ``T_level_from_site``; actors ``boxes`` come first in the ids."""
    actors = boxes.transform(T_level_from_site, "level")
    b = world.buildings
    bld = Boxes3D(b.center, b.size, b.yaw, None, "site").transform(T_level_from_site, "level")
    c = world.clutter
    cxyz = transform_points(T_level_from_site, np.concatenate([c.xy, np.zeros((len(c.xy), 1))], axis=1))
    dz = T_level_from_site[2, 3]
    T_site_from_level = invert(T_level_from_site)

    def ground(xy_level: np.ndarray) -> np.ndarray:
        xy = xy_level @ T_site_from_level[:2, :2].T + T_site_from_level[:2, 3]
        return world.ground_reflectivity(xy)

    sweep = cast(
        grid,
        np.concatenate([actors.center, bld.center]), np.concatenate([actors.size, bld.size]),
        np.concatenate([actors.yaw, bld.yaw]), np.concatenate([reflectivity, b.reflectivity]),
        cxyz[:, :2], c.radius, c.z0 + dz, c.z1 + dz, c.reflectivity, rng, ground_reflectivity=ground,
    )
    n = len(boxes)
    return Sweep(sweep.points, sweep.hit_id, sweep.box_points[:n], sweep.box_unoccluded[:n], sweep.box_truncated[:n]), actors


def simulate_sequence(config: SimConfig, index: int, vehicle_frame_start: int, infra_frame_start: int,
                      books: dict[str, TrackIdBook] | None = None,
                      on_frame: Callable[[], None] | None = None) -> SimulatedSequence:
    """Simulate sequence number ``index`` of a dataset.

    Args:
        config: the simulator config (its seed and this index determine everything).
        index: sequence number (the vehicle sequence id is ``f"{index:04d}"``).
        vehicle_frame_start, infra_frame_start: first frame number of each side.
        books: track-id books "veh", "inf", "coop" shared over the dataset (fresh ones when None).
        on_frame: called after each simulated frame pair (progress reporting).
    """
    books = books or {k: TrackIdBook() for k in ("veh", "inf", "coop")}
    for b in books.values():
        b.new_sequence()
    rng = np.random.default_rng(np.random.SeedSequence([int(config.seed), int(index)]))
    world = build_intersection(rng, config.lanes_per_direction, config.infra_corner_offset_m, config.parked_per_curb,
                               config.clutter_per_corner, config.infra_roadside_m)
    ego = plan_ego(rng, world, config.ego_speed_mps, config.ego_start_m)
    traffic = simulate_traffic(rng, world, ego, config.seconds, config.warmup_s, config.sim_dt_s,
                               config.vehicle_rate_per_lane_hz, config.cyclist_share, config.pedestrians,
                               config.signal_green_s)
    # every draw below is made whatever its magnitude, so that changing a magnitude (even to zero)
    # keeps the rest of the sequence (scene, motion, noise) unchanged
    phase = float(rng.uniform(0.0, 1.0)) * config.infra_phase_max_s
    icfg = config.infrastructure_lidar
    infra_h = float(icfg.height_m * rng.uniform(0.85, 1.15))
    pitch_jitter = float(rng.uniform(-2.0, 2.0))
    infra_pitch = icfg.pitch_deg + pitch_jitter if icfg.pitch_deg else 0.0
    veh_grid = RayGrid.build(config.vehicle_lidar)
    inf_grid = RayGrid.build(icfg, height_m=infra_h, pitch_deg=infra_pitch)
    mount = lidar_mount(config.vehicle_lidar.height_m, np.deg2rad(rng.uniform(-1.0, 1.0)))
    calib_err = CalibrationError.draw(rng, config.calib_error_m, config.calib_error_deg)
    sys_noise = rng.standard_normal(2) * config.system_error_noise_m

    T_world_from_site = world.T_world_from_site
    # the sensor's level frame (where rays are cast) and the written virtual LiDAR frame: same axes and
    # vertical line, origins ``infra_h`` and ``virtual_lidar_height_m`` above the ground
    T_site_from_sensor = make_transform(rotation_z(world.infra_yaw), world.infra_position + [0.0, 0.0, infra_h])
    T_sensor_from_site = invert(T_site_from_sensor)
    T_site_from_inf = make_transform(rotation_z(world.infra_yaw),
                                     world.infra_position + [0.0, 0.0, config.virtual_lidar_height_m])
    T_inf_from_site = invert(T_site_from_inf)
    T_inf_from_sensor = compose(T_inf_from_site, T_site_from_sensor)
    T_world_from_inf = compose(T_world_from_site, T_site_from_inf)
    T_world_from_inf_written = calib_err.apply(T_world_from_inf)
    reference_inf = transform_points(T_inf_from_site, np.zeros((1, 3)))[0]

    # a separate stream, so that dropping frames does not change anything else of the sequence
    drop_rng = np.random.default_rng(np.random.SeedSequence([int(config.seed), int(index), 1]))
    seq_id = f"{index:04d}"
    inf_seq_id = f"{INFRA_SEQUENCE_ID_BASE + index:04d}"
    loc = f"sim_{config.seed}_{index:04d}"
    t0 = BASE_TIMESTAMP_S + 1000.0 * index
    veh_frames: list[AgentFrame] = []
    inf_frames: list[AgentFrame] = []
    pairs: list[CooperativePair] = []
    veh_pts, inf_pts, coop_n, coop_frames = [], [], [], []
    counts = {"veh": 0, "inf": 0, "veh_inf": 0}
    T_true = []
    dropped_ids: list[str] = []
    for k in range(config.frames_per_sequence):
        t_v = 0.1 + k / config.frame_rate_hz
        t_i = t_v - phase
        vid = f"{vehicle_frame_start + k:06d}"
        iid = f"{infra_frame_start + k:06d}"

        # vehicle sweep at t_v (the ego car itself is not cast)
        snap_v = traffic.snapshot(t_v)
        T_site_from_lidar = compose(T_site_from_ego(traffic, t_v), mount)
        T_lidar_from_site = invert(T_site_from_lidar)
        others = ~snap_v.is_ego
        sweep_v, boxes_v = _cast_in(veh_grid, T_lidar_from_site, _site_boxes(snap_v).select(others),
                                    snap_v.reflectivity[others], world, rng)
        boxes_v = Boxes3D(boxes_v.center, boxes_v.size, boxes_v.yaw, boxes_v.velocity, "vehicle_lidar")
        obs_v = side_labels(boxes_v, snap_v.uid[others], snap_v.spd_type[others], sweep_v.box_points,
                            sweep_v.box_unoccluded, np.zeros(int(others.sum()), dtype=bool), config.min_points,
                            books["veh"], "veh", vid)

        # infrastructure sweep at t_i (sees the ego car too)
        snap_i = traffic.snapshot(t_i)
        sweep_i, boxes_i = _cast_in(inf_grid, T_sensor_from_site, _site_boxes(snap_i), snap_i.reflectivity, world,
                                    rng)
        boxes_i = boxes_i.transform(T_inf_from_sensor, "infrastructure_lidar")
        inf_points = fixed_points(transform_points(T_inf_from_sensor, sweep_i.points))  # float32, 1e-5 m grid
        obs_i = side_labels(boxes_i, snap_i.uid, snap_i.spd_type, sweep_i.box_points, sweep_i.box_unoccluded,
                            sweep_i.box_truncated, config.min_points, books["inf"], "inf", iid)

        # cooperative labels at t_v in the true vehicle LiDAR frame
        coop = cooperative_labels(_site_boxes(snap_v).transform(T_lidar_from_site, "vehicle_lidar"), snap_v.uid,
                                  snap_v.spd_type, obs_v, obs_i, traffic.ego_uid, books["coop"], vid)

        T_world_from_ego_true = compose(T_world_from_site, T_site_from_ego(traffic, t_v))
        T_world_from_ego_written = written_pose(
            T_world_from_ego_true, localization_noise(rng, config.localization_noise_m, config.localization_noise_deg))
        offset = system_error_offset(compose(T_world_from_ego_true, mount), compose(T_world_from_ego_written, mount),
                                     T_world_from_inf, T_world_from_inf_written, reference_inf,
                                     config.system_error_fraction, sys_noise)
        veh_frames.append(AgentFrame(AgentRole.VEHICLE, vid, seq_id, t0 + t_v, sweep_v.points, T_world_from_ego_written,
                                     mount, obs_v.labels, loc))
        dropped = config.infra_drop_rate > 0 and drop_rng.random() < config.infra_drop_rate
        if dropped:
            dropped_ids.append(iid)
        else:
            inf_frames.append(AgentFrame(AgentRole.INFRASTRUCTURE, iid, inf_seq_id, t0 + t_i, inf_points,
                                         T_world_from_inf_written, np.eye(4), obs_i.labels, loc))
        pairs.append(CooperativePair(vid, iid, offset, coop))
        T_true.append(compose(T_world_from_ego_true, mount))
        veh_pts.append(len(sweep_v.points))
        inf_pts.append(len(sweep_i.points))
        coop_n.append(len(coop))
        for s in coop.from_side:
            counts[str(s)] += 1
        near = np.hypot(coop.boxes.center[:, 0], coop.boxes.center[:, 1]) < COOPERATION_RADIUS_M
        coop_frames.append(bool(np.any(near & (coop.inf_track_id != "-1"))))
        if on_frame is not None:
            on_frame()
    record = SequenceRecord(seq_id, inf_seq_id, veh_frames, inf_frames, pairs)
    truth = SequenceTruth(phase, dropped_ids, calib_err, T_world_from_inf, np.stack(T_true), world, traffic)
    return SimulatedSequence(record, truth, veh_pts, inf_pts, coop_n, counts, coop_frames)


def make_split(sequence_ids: list[str], fractions: tuple[float, float, float], seed: int) -> DatasetSplit:
    """Assign sequences to train / val / test by the given shares (shuffled with ``seed``).

    Every split with a positive share gets at least one sequence while there are enough.
    """
    ids = list(sequence_ids)
    order = np.random.default_rng(np.random.SeedSequence([int(seed), 7919])).permutation(len(ids))
    ids = [ids[i] for i in order]
    f = np.asarray(fractions, dtype=np.float64) / float(np.sum(fractions))
    n = len(ids)
    counts = np.floor(f * n).astype(int)
    for i in np.argsort(-(f * n - counts)):
        if counts.sum() >= n:
            break
        counts[i] += 1
    for i in range(3):  # a positive share gets at least one sequence, taken from the largest split
        if f[i] > 0 and counts[i] == 0 and n >= int(np.count_nonzero(f)):
            j = int(np.argmax(counts))
            counts[j] -= 1
            counts[i] += 1
    a, b = counts[0], counts[0] + counts[1]
    return DatasetSplit(train=sorted(ids[:a]), val=sorted(ids[a:b]), test=sorted(ids[b:]))


def simulate(out_dir: str | Path, config: SimConfig, progress: bool = True, pcd_encoding: str = "binary") -> SimSummary:
    """Simulate ``config.sequences`` sequences and write them as a V2X-Seq-SPD root at ``out_dir``.

    Args:
        out_dir: the dataset root (created; existing files of the same names are overwritten).
        config: the simulator config.
        progress: show a tqdm bar over frame pairs.
        pcd_encoding: PCD encoding of the point clouds ("binary", "binary_compressed", "ascii").

    Returns:
        The closing ``SimSummary``.
    """
    from tqdm import tqdm

    from letvic.data.spd_writer import SPDWriter

    start = time.perf_counter()
    n_frames = config.frames_per_sequence
    n_sequences = config.sequences + config.extra_train_sequences
    if INFRA_FRAME_ID_BASE + n_sequences * n_frames > 999999:
        from letvic.errors import ConfigError

        raise ConfigError(f"{n_sequences} sequences x {n_frames} frames exceed the 6-digit SPD frame ids")
    books = {k: TrackIdBook() for k in ("veh", "inf", "coop")}
    writer = SPDWriter(out_dir, pcd_encoding=pcd_encoding)
    veh_pts: list[int] = []
    inf_pts: list[int] = []
    coop_n: list[int] = []
    coop_frames: list[bool] = []
    counts = {"veh": 0, "inf": 0, "veh_inf": 0}
    ids = []
    bar = tqdm(total=n_sequences * n_frames, unit="pair", desc="simulate", disable=not progress)
    for i in range(n_sequences):
        seq = simulate_sequence(config, i, i * n_frames, INFRA_FRAME_ID_BASE + i * n_frames, books,
                                on_frame=lambda: bar.update(1))
        writer.add_sequence(seq.record)
        ids.append(seq.record.sequence_id)
        veh_pts += seq.vehicle_points
        inf_pts += seq.infrastructure_points
        coop_n += seq.cooperative_objects
        coop_frames += seq.cooperative_frames
        for k, v in seq.from_side_counts.items():
            counts[k] += v
    bar.close()
    split = make_split(ids[: config.sequences], config.split_fractions, config.seed)
    split = replace(split, train=sorted(split.train + ids[config.sequences:]))  # extra_train_sequences
    writer.finish(split)
    total = max(1, sum(counts.values()))
    summary = SimSummary(
        root=Path(out_dir), sequences=n_sequences, frames=len(coop_n), split=split,
        objects_per_frame=float(np.mean(coop_n)), vehicle_points_per_frame=float(np.mean(veh_pts)),
        infrastructure_points_per_frame=float(np.mean(inf_pts)), share_only_infrastructure=counts["inf"] / total,
        share_only_vehicle=counts["veh"] / total, share_both=counts["veh_inf"] / total,
        share_cooperative_frames=float(np.mean(coop_frames)),
        seconds=time.perf_counter() - start,
    )
    _write_provenance(Path(out_dir) / PROVENANCE_FILE, config, summary)
    return summary


def _write_provenance(path: Path, config: SimConfig, summary: SimSummary) -> None:
    """Record the config and the closing figures next to the dataset (ignored by SPD readers)."""
    import dataclasses
    import json

    from letvic import __version__

    figures = {k: v for k, v in dataclasses.asdict(summary).items() if k not in ("root", "split")}
    path.write_text(json.dumps({"letvic_version": __version__, "config": dataclasses.asdict(config),
                                "summary": figures}, indent=1), encoding="utf-8")
