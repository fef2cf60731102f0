"""Native, lazy reader of a V2X-Sim 2.0 root: ``V2XSimDataset[i]`` is a :class:`CooperativeFrame`.

It has the interface of :class:`letvic.data.spd_reader.SPDDataset` (``len``, ``get``, ``entries``,
``frame_ids``, ``sequences``, ``clip``, ``stats``, ...), so the model, the baselines, the suite and
``letvic inspect`` / ``show`` take either. The constructor reads the tables
(:mod:`letvic.data.v2xsim_tables`); sweep files are read when a frame is requested.

The LET-VIC V2I setup (RESEARCH section 4.2): one vehicle and one roadside unit; the ego vehicle is
agent ``vehicle_agent`` (default 1, channel ``LIDAR_TOP_id_1``) and the roadside unit agent
``roadside_agent`` (default 0, ``LIDAR_TOP_id_0``); other agents are ignored. A scene is a sequence,
a sample (one 5 Hz key frame, all agents) a cooperative entry:

- sequence id: the scene name ("scene_5"); vehicle frame id: the sample token (the sample token of
  results files, as in nuScenes); infrastructure frame id: the roadside sweep's sample_data token;
- vehicle / infrastructure ``T_world_from_ego`` = that agent's ``ego_pose`` at the sweep,
  ``T_ego_from_lidar`` = its ``calibrated_sensor``; ``T_veh_from_inf = inv(T_world_from_veh_lidar)
  @ T_world_from_inf_lidar`` (no ``system_error_offset``: the simulator's poses are exact);
- points: the first four floats (x, y, z, intensity) of the 5-float ``.bin`` sweep, in the LiDAR frame;
- timestamps: microseconds; tables whose timestamps are all below 1e6 hold V2X-Sim's raw key-frame
  counters instead, one count per 0.2 s key frame (LET-VIC's ``process_timestamp``: (ts + 1000 *
  scene) / 5 seconds; the scene offset is irrelevant within a sequence and left out here);
- latency: both conventions of :mod:`letvic.data.latency` over the samples of a scene: DAIR takes
  the roadside sweep of the sample k key frames earlier (none before the scene's first sample),
  LETVIC the roadside sweep of the entry k entries earlier (none for the first k entries);
- split: LET-VIC's ``generate_split_data``: of every ten scenes 1-10, 11-20, ... scenes 1, 2, 3, 4,
  10 are train, 5, 6 val, 7, 8, 9 test (50 / 20 / 30 of the 100 scenes), or the ``batch_split`` of a
  given split file (LET-VIC's ``v2x-sim-split.json`` layout: scene names per split).

Ground truth (:class:`GTValidity`): the sample's annotations (world boxes shared by all agents;
nuScenes ``size`` [w, l, h] becomes (l, w, h)) in the vehicle LiDAR frame, kept where the LET-VIC
converter keeps them (``valid_points_yx`` and the cooperative ``valid_flag``): centre inside the
vehicle's field of view (forward x in [0, 50] m within +-45 degrees of the LiDAR x axis) OR inside
the roadside unit's (the same rule in the roadside LiDAR frame of the sample, or of the nearest
sample of the scene with a roadside sweep when this one has none: the units are static), AND
inside the +-50 m square of the vehicle LiDAR frame. ``from_side`` is "veh", "inf" or "veh_inf" by which field of view holds it;
``track_id`` (and ``veh_track_id`` / ``inf_track_id`` where that side's field holds it) is the
instance token. Velocity: the finite difference of the instance's world centre between the
neighbouring samples of the scene (central, one-sided, or zero - as the SPD reader), rotated into
the vehicle LiDAR frame. Each agent's own ``labels`` are the annotations whose centre lies inside
the +-50 m square of its LiDAR frame.

Fallbacks, counted in :attr:`V2XSimDataset.stats` and logged once per kind: a sample without a
roadside sweep record (``missing_infrastructure_frames``), a delay reaching before the scene start
(``latency_before_start``) or a roadside sweep file missing on disk (``missing_infrastructure_files``)
gives ``infrastructure=None``; a scene without the vehicle agent is skipped
(``scenes_without_vehicle``); boxes with a dimension <= 0 (``zero_size_boxes``; the LET-VIC
converter instead sets a zero width to 1 m), boxes longer or wider than ``MAX_BOX_LENGTH_M`` or taller
than ``MAX_BOX_HEIGHT_M`` (``implausible_boxes``; a far centre needs no check here: the boxes are world
boxes, and only those within the +-50 m square of a LiDAR are kept) and of unmapped categories
(``unmapped_types``) are dropped; non-finite point rows are dropped (``nan_points``) and intensities
outside 0-255 clipped into it (``intensity_out_of_range``). Everything else - a missing or bad
table, a vehicle sweep file that is missing or truncated - raises
:class:`~letvic.errors.DataFormatError` naming the file and the field.
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from letvic.data.classes import MAX_BOX_HEIGHT_M, MAX_BOX_LENGTH_M, ClassMapping, plausible_size, v2xsim_class_mapping
from letvic.data.latency import (LatencyConvention, PairingStatus, frame_interval_s, frames_at_interval,
                                 pair_sequence)
from letvic.data.lidar_bin import read_lidar_bin_with_count
from letvic.data.spd_calib import read_json
from letvic.data.spd_reader import MAX_ABS_LATENCY_S, NEGATIVE_LATENCY_WARN_S, ReaderStats
from letvic.data.sequence_access import SequenceAccess
from letvic.data.structures import AgentFrame, AgentRole, CooperativeFrame, ObjectLabels
from letvic.data.v2xsim_tables import Annotation, SweepRecord, V2XSimTables, lidar_channel
from letvic.errors import ConfigError, DataFormatError
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import invert, transform_points

logger = logging.getLogger("letvic.data")

#: Seconds per count of V2X-Sim's raw key-frame timestamps (5 Hz key frames).
KEYFRAME_INTERVAL_S = 0.2
#: Tables whose timestamps are all below this hold key-frame counters, not microseconds.
COUNTER_TIMESTAMP_LIMIT = 1e6
_LABEL_CACHE_SIZE = 64


@dataclass(frozen=True)
class FieldOfView:
    """The wedge of an agent's LiDAR frame in which LET-VIC's converter counts an object as seen.

    A ground-plane point (x, y) is inside when ``0 <= x <= max_forward_m`` and its bearing
    ``|atan2(y, x)| <= half_angle_deg`` (the converter's ``valid_points_yx``: ``|y| <= x <= 50``).
    ``half_angle_deg >= 180`` keeps every direction (XET-V2X's 360-degree roadside), bounded by the
    GT square alone.

    Attributes:
        half_angle_deg: half opening angle (degrees). max_forward_m: largest forward distance (metres).
    """

    half_angle_deg: float = 45.0
    max_forward_m: float = 50.0

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(N,) bool for (N, >=2) points in this agent's LiDAR frame (metres)."""
        xy = np.asarray(xy, dtype=np.float64)
        if self.half_angle_deg >= 180.0:
            return np.ones(len(xy), dtype=bool)
        x, y = xy[:, 0], xy[:, 1]
        bearing = np.abs(np.arctan2(y, x))
        return (x >= 0.0) & (x <= self.max_forward_m) & (bearing <= np.deg2rad(self.half_angle_deg))


@dataclass(frozen=True)
class GTValidity:
    """Which annotations of a sample are ground truth (the LET-VIC converter's rule by default).

    Attributes:
        vehicle: the vehicle's field of view. roadside: the roadside unit's (None: vehicle only).
        half_extent_m: a GT centre must also lie within +-half_extent_m of the vehicle LiDAR in x
            and y; each agent's own labels are the annotations within this square of its LiDAR.
    """

    vehicle: FieldOfView = field(default_factory=FieldOfView)
    roadside: FieldOfView | None = field(default_factory=FieldOfView)
    half_extent_m: float = 50.0

    def in_square(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        return (np.abs(xy[:, 0]) <= self.half_extent_m) & (np.abs(xy[:, 1]) <= self.half_extent_m)


@dataclass
class V2XSimStats(ReaderStats):
    """:class:`~letvic.data.spd_reader.ReaderStats` plus the V2X-Sim-only counter.

    Attributes:
        scenes_without_vehicle: scenes skipped because no sample has the vehicle agent's sweep.
    """

    scenes_without_vehicle: int = 0


@dataclass(frozen=True)
class V2XSimEntry:
    """One sample after latency pairing (the attributes :class:`~letvic.data.spd_reader.CooperativeEntry`
    shares, plus where the sample sits).

    Attributes:
        vehicle_frame: the sample token. sequence_id: the scene name.
        synchronous_infrastructure_frame: the roadside sweep token of this sample (None: none).
        infrastructure_frame: the roadside sweep used at the requested latency (None: none).
        status: why ``infrastructure_frame`` is None (``OK`` otherwise).
        latency_frames: the delay k in key frames. system_error_offset: always (0, 0).
        position: the sample's index among its scene's samples.
    """

    vehicle_frame: str
    sequence_id: str
    synchronous_infrastructure_frame: str | None
    infrastructure_frame: str | None
    status: PairingStatus
    latency_frames: int
    system_error_offset: tuple[float, float] = (0.0, 0.0)
    position: int = 0


def letvic_split_of(scene_number: int) -> str:
    """LET-VIC's split of scene ``scene_<N>``: N mod 10 in 1-4 or 0 train, 5-6 val, 7-9 test."""
    r = int(scene_number) % 10
    return "val" if r in (5, 6) else "test" if r in (7, 8, 9) else "train"


class V2XSimDataset(SequenceAccess):
    """A V2X-Sim 2.0 root (or a split of it) as an indexable sequence of cooperative frames.

    Args:
        root: the folder holding ``<version>/`` (the tables) and ``sweeps/``.
        split: "train", "val", "test" (LET-VIC's scene split, or ``split_file``'s) or None (all).
        latency_frames: delay k in key frames (>= 0). latency_ms: a delay in milliseconds instead.
        latency_convention: DAIR or LETVIC pairing.
        class_mapping: category name -> class (default :func:`letvic.data.classes.v2xsim_class_mapping`).
        split_file: a JSON with ``batch_split.{train,val,test}`` lists of scene names.
        vehicle_agent, roadside_agent: agent ids of the ego vehicle and the roadside unit.
        validity: the GT rule. version: the table folder name (default: the only one).

    Raises:
        DataFormatError: a missing or malformed table / split file (file and field named).
        ConfigError: an unknown split, bad latency arguments, equal agent ids.
    """

    def __init__(
        self,
        root: str | Path,
        split: str | None = None,
        latency_frames: int = 0,
        latency_ms: float | None = None,
        latency_convention: LatencyConvention = LatencyConvention.LETVIC,
        class_mapping: ClassMapping | None = None,
        split_file: Path | None = None,
        vehicle_agent: int = 1,
        roadside_agent: int = 0,
        validity: GTValidity | None = None,
        version: str | None = None,
    ) -> None:
        self.root = Path(root)
        self.split = split
        self.latency_convention = LatencyConvention.parse(latency_convention) if isinstance(
            latency_convention, str) else latency_convention
        self.class_mapping = class_mapping or v2xsim_class_mapping()
        self.validity = validity or GTValidity()
        self.stats = V2XSimStats()
        if latency_ms is not None and latency_frames:
            raise ConfigError("give either latency_frames or latency_ms, not both")
        if latency_frames < 0 or (latency_ms is not None and latency_ms < 0):
            raise ConfigError(f"latency must be >= 0, got latency_frames={latency_frames}, latency_ms={latency_ms}")
        if int(vehicle_agent) == int(roadside_agent):
            raise ConfigError(f"vehicle_agent and roadside_agent must differ, both are {vehicle_agent}")
        if split is not None and split not in ("train", "val", "test"):
            raise ConfigError(f"unknown split {split!r}; expected one of train, val, test")
        if not self.root.is_dir():
            raise DataFormatError(self.root, "dataset root is not a folder")
        self.vehicle_channel, self.roadside_channel = lidar_channel(vehicle_agent), lidar_channel(roadside_agent)
        self._seen: set[tuple[str, str]] = set()
        self._warned: set[str] = set()
        self._labels: OrderedDict[str, tuple[list[Annotation], np.ndarray, np.ndarray]] = OrderedDict()
        self.tables = V2XSimTables.load(self.root, (self.vehicle_channel, self.roadside_channel), version)
        sweeps = self.tables.sweeps
        self._vehicle: dict[str, SweepRecord] = {}
        self._infra: dict[str, SweepRecord] = {}
        self._scene_of_sample: dict[str, tuple[str, int]] = {}
        self._scene_samples = {s.name: s.samples for s in self.tables.scenes}
        raw = [s.timestamp_raw for s in sweeps.values()]
        self._counter_timestamps = bool(raw) and max(raw) < COUNTER_TIMESTAMP_LIMIT
        keep = self._scene_filter(split, split_file)

        self._entries: list[V2XSimEntry] = []
        self._sequences: dict[str, list[int]] = {}
        scenes = sorted(self.tables.scenes, key=lambda s: (s.number is None, s.number or 0, s.name))
        for scene in scenes:
            for pos, sample in enumerate(scene.samples):
                self._scene_of_sample[sample] = (scene.name, pos)
            if keep is not None and scene.name not in keep:
                continue
            rows = [(pos, sample) for pos, sample in enumerate(scene.samples)
                    if (sample, self.vehicle_channel) in sweeps]
            if not rows:
                self._count("scenes_without_vehicle", scene.name,
                            message=f"scene {scene.name} has no {self.vehicle_channel} sweep; skipped")
                continue
            if scene.name in self._sequences:
                raise DataFormatError(self.tables.table_path("scene"), f"scene name {scene.name!r} appears twice",
                                      field="name")
            if latency_ms is not None:
                interval_s = frame_interval_s([self._seconds(sweeps[(s, self.vehicle_channel)]) for _, s in rows])
                k, interval_ms = frames_at_interval(latency_ms, interval_s), 1000.0 * interval_s
                if abs(k * interval_ms - latency_ms) > 1.0:
                    self._count("latency_rounded", scene.name,
                                message=f"scene {scene.name}: a latency of {latency_ms:g} ms is not a whole number of "
                                        f"its {interval_ms:.0f} ms key frames; using {k} frame(s) = {k * interval_ms:.0f} ms")
            else:
                k = int(latency_frames)
            # pair over sample positions ("000003"): DAIR's "frame id - k" is "k key frames earlier"
            position_id = {pos: f"{pos:06d}" for pos, s in enumerate(scene.samples)
                           if (s, self.roadside_channel) in sweeps}
            sync = [position_id.get(pos) for pos, _ in rows]
            pairings = pair_sequence(sync, k, self.latency_convention, set(position_id.values()),
                                     ((0, len(scene.samples) - 1),))
            self._sequences[scene.name] = []
            for (pos, sample), pairing in zip(rows, pairings):
                vehicle = sweeps[(sample, self.vehicle_channel)]
                self._vehicle[sample] = vehicle
                own = sweeps.get((sample, self.roadside_channel))
                chosen = None
                if pairing.infrastructure_frame is not None:
                    rec = sweeps[(scene.samples[int(pairing.infrastructure_frame)], self.roadside_channel)]
                    self._infra[rec.token] = rec
                    chosen = rec.token
                    self._check_latency(sample, scene.name, self._seconds(vehicle) - self._seconds(rec))
                if own is not None:
                    self._infra[own.token] = own
                self._count_pairing(pairing.status, sample, scene.name, pos, k)
                self._sequences[scene.name].append(len(self._entries))
                self._entries.append(V2XSimEntry(sample, scene.name, None if own is None else own.token, chosen,
                                                 pairing.status, k, (0.0, 0.0), pos))

    def _check_latency(self, sample: str, scene: str, latency: float) -> None:
        """Refuse an absurd latency, count a reversed one (as SPDDataset; docs/data.md "Timestamps")."""
        if abs(latency) > MAX_ABS_LATENCY_S:
            raise DataFormatError(self.tables.table_path("sample_data"),
                                  f"scene {scene}, sample {sample}: the paired vehicle and roadside sweeps are "
                                  f"{latency:.6g} s apart (|latency| must be <= {MAX_ABS_LATENCY_S:g} s)",
                                  field="timestamp")
        if latency < -NEGATIVE_LATENCY_WARN_S:
            self._count("negative_latency", sample,
                        message=f"scene {scene}, sample {sample}: the roadside sweep is {-latency:.3f} s later than "
                                "the vehicle's (a negative latency; reversed timestamps?)")

    # ------------------------------------------------------------------ index
    def _seconds(self, rec: SweepRecord) -> float:
        return rec.timestamp_raw * KEYFRAME_INTERVAL_S if self._counter_timestamps else rec.timestamp_raw / 1e6

    def _scene_filter(self, split: str | None, split_file: Path | None) -> set[str] | None:
        if split is None:
            return None
        if split_file is not None:
            path = Path(split_file)
            obj = read_json(path)
            try:
                names = obj["batch_split"][split]
            except (TypeError, KeyError):
                raise DataFormatError(path, f"missing the list of {split} scene names",
                                      field=f"batch_split.{split}") from None
            if not isinstance(names, list):
                raise DataFormatError(path, "expected a list of scene names", field=f"batch_split.{split}")
            unknown = sorted({str(n) for n in names} - {s.name for s in self.tables.scenes})
            if unknown:
                raise DataFormatError(path, f"names scene(s) {unknown[:5]} that {self.tables.table_path('scene')} "
                                      "does not have", field=f"batch_split.{split}")
            return {str(n) for n in names}
        keep = set()
        for i, scene in enumerate(self.tables.scenes):
            if scene.number is None:
                raise DataFormatError(self.tables.table_path("scene"), f"scene name {scene.name!r} is not "
                                      "'scene_<N>', so LET-VIC's split does not apply; give a split_file",
                                      field=f"[{i}].name")
            if letvic_split_of(scene.number) == split:
                keep.add(scene.name)
        return keep

    def _count(self, kind: str, key: str, n: int = 1, message: str = "") -> None:
        if n <= 0 or (kind, key) in self._seen:
            return
        self._seen.add((kind, key))
        setattr(self.stats, kind, getattr(self.stats, kind) + n)
        if kind not in self._warned:
            self._warned.add(kind)
            logger.warning("%s: %s (further cases are only counted in V2XSimDataset.stats.%s)",
                           self.root, message or kind.replace("_", " "), kind)

    def _count_pairing(self, status: PairingStatus, sample: str, scene: str, pos: int, k: int) -> None:
        if status is PairingStatus.MISSING_FRAME:
            which = "this sample" if k == 0 else f"the sample {k} key frame(s) earlier"
            self._count("missing_infrastructure_frames", f"{scene}:{pos}:{k}",
                        message=f"scene {scene}, sample {sample}: {which} has no {self.roadside_channel} sweep; "
                                "using vehicle only")
        elif status is PairingStatus.BEFORE_START:
            self._count("latency_before_start", sample,
                        message=f"scene {scene}, sample {sample}: the delayed roadside sweep would precede the scene "
                                "start; using vehicle only")

    # ------------------------------------------------------------------ public API (as SPDDataset)
    @property
    def entries(self) -> list[V2XSimEntry]:
        """The samples in dataset order (after latency pairing)."""
        return list(self._entries)

    def get(self, index: int, load_points: bool = True) -> CooperativeFrame:
        """The cooperative frame at ``index`` (``load_points=False``: (0, 4) points, all else complete)."""
        entry = self._entries[self._position(index)]
        vehicle = self.vehicle_frame(entry.vehicle_frame, load_points)
        infra = None
        if entry.infrastructure_frame is not None:
            infra = self.infrastructure_frame(entry.infrastructure_frame, load_points)
        T_veh_from_inf, latency_s = None, 0.0
        if infra is not None:
            T_veh_from_inf = invert(vehicle.T_world_from_lidar) @ infra.T_world_from_lidar
            latency_s = float(vehicle.timestamp - infra.timestamp)
        return CooperativeFrame(vehicle=vehicle, infrastructure=infra, T_veh_from_inf=T_veh_from_inf,
                                latency_s=latency_s, gt=self.ground_truth(index), latency_frames=entry.latency_frames,
                                system_error_offset=entry.system_error_offset)

    def vehicle_frame(self, frame_id: str, load_points: bool = True) -> AgentFrame:
        """The vehicle sweep of sample ``frame_id`` (errors on a missing or corrupt sweep file)."""
        return self._agent_frame(self._vehicle[frame_id], AgentRole.VEHICLE, load_points)

    def infrastructure_frame(self, frame_id: str, load_points: bool = True) -> AgentFrame | None:
        """The roadside sweep ``frame_id`` (a sample_data token), or None (counted) when it or its file is missing."""
        rec = self._infra.get(frame_id)
        if rec is None:
            self._count("missing_infrastructure_frames", frame_id,
                        message=f"roadside sweep {frame_id} is not a key-frame {self.roadside_channel} record")
            return None
        if not rec.path.is_file():
            self._count("missing_infrastructure_files", frame_id,
                        message=f"roadside sweep {frame_id}: file {rec.path} is missing; using vehicle only")
            return None
        return self._agent_frame(rec, AgentRole.INFRASTRUCTURE, load_points)

    def ground_truth(self, index: int) -> ObjectLabels:
        """GT of entry ``index``: boxes in "vehicle_lidar" at vehicle time (see the module docstring)."""
        entry = self._entries[index % len(self)]
        sample = entry.vehicle_frame
        anns, world, keep = self._sample_boxes(sample)
        T_lidar_from_world = invert(self._vehicle[sample].T_world_from_lidar)
        boxes = world.transform(T_lidar_from_world, "vehicle_lidar")
        veh = self.validity.vehicle.contains(boxes.center)
        inf = np.zeros(len(anns), dtype=bool)
        rsu = self._roadside_pose_sweep(sample)
        if self.validity.roadside is not None and rsu is not None and len(anns):
            inf = self.validity.roadside.contains(transform_points(invert(rsu.T_world_from_lidar), world.center))
        valid = keep & (veh | inf) & self.validity.in_square(boxes.center)
        tokens = np.array([a.instance_token for a in anns], dtype=object)
        side = np.where(veh & inf, "veh_inf", np.where(veh, "veh", "inf")).astype(object)
        labels = ObjectLabels(
            boxes, spd_type=[a.category for a in anns],
            class_name=[self.class_mapping.class_of(a.category) or "" for a in anns], track_id=tokens,
            token=[a.token for a in anns], from_side=side,
            veh_track_id=np.where(veh, tokens, "-1").astype(object), inf_track_id=np.where(inf, tokens, "-1").astype(object))
        return labels.select(np.flatnonzero(valid))

    # ------------------------------------------------------------------ reading
    def _roadside_pose_sweep(self, sample: str) -> SweepRecord | None:
        """The roadside sweep record of ``sample``, else of the nearest sample of its scene that has one
        (V2X-Sim's roadside units do not move), else None."""
        scene, pos = self._scene_of_sample[sample]
        samples = self._scene_samples[scene]
        for p in sorted(range(len(samples)), key=lambda q: (abs(q - pos), q)):
            rec = self.tables.sweeps.get((samples[p], self.roadside_channel))
            if rec is not None:
                return rec
        return None

    def _sample_boxes(self, sample: str) -> tuple[list[Annotation], Boxes3D, np.ndarray]:
        """A sample's annotations, their world boxes with velocity, and the mask of mapped, non-degenerate ones."""
        cached = self._labels.get(sample)
        if cached is not None:
            self._labels.move_to_end(sample)
            anns, world_arrays, keep = cached
            return anns, Boxes3D(*world_arrays, frame="world"), keep
        anns = self.tables.sample_annotations(sample)
        path = str(self.tables.table_path("sample_annotation")) + f"#{sample}"
        sizes = np.array([a.size for a in anns]).reshape(-1, 3)
        zero = sizes.min(axis=1, initial=np.inf) <= 0
        implausible = ~plausible_size(sizes) & ~zero
        unmapped = np.array([self.class_mapping.class_of(a.category) is None for a in anns], dtype=bool) & ~zero
        unmapped &= ~implausible
        self._count("zero_size_boxes", path, int(zero.sum()),
                    message=f"sample {sample}: {int(zero.sum())} boxes with a zero dimension dropped")
        self._count("implausible_boxes", path, int(implausible.sum()),
                    message=f"sample {sample}: {int(implausible.sum())} boxes longer or wider than "
                            f"{MAX_BOX_LENGTH_M:g} m or taller than {MAX_BOX_HEIGHT_M:g} m dropped")
        self._count("unmapped_types", path, int(unmapped.sum()),
                    message=f"sample {sample}: {int(unmapped.sum())} boxes of categories the class mapping does not "
                            "map dropped")
        center = np.array([a.center for a in anns]).reshape(-1, 3)
        velocity = self._velocities(sample, anns, center)
        arrays = (center, sizes, np.array([a.yaw for a in anns]), velocity)
        keep = ~zero & ~implausible & ~unmapped
        self._labels[sample] = (anns, arrays, keep)
        if len(self._labels) > _LABEL_CACHE_SIZE:
            self._labels.popitem(last=False)
        return anns, Boxes3D(*arrays, frame="world"), keep

    def _sample_seconds(self, sample: str) -> float:
        raw = self.tables.sample_timestamp[sample]
        return raw * KEYFRAME_INTERVAL_S if self._counter_timestamps else raw / 1e6

    def _velocities(self, sample: str, anns: list[Annotation], center: np.ndarray) -> np.ndarray:
        """(N, 2) world velocities by finite differences over the neighbouring samples of the scene."""
        scene, pos = self._scene_of_sample[sample]
        samples = self._scene_samples[scene]
        t0 = self._sample_seconds(sample)
        neighbours = []
        for p in (pos - 1, pos + 1):
            if 0 <= p < len(samples):
                first: dict[str, np.ndarray] = {}
                for a in self.tables.sample_annotations(samples[p]):
                    first.setdefault(a.instance_token, a.center[:2])
                neighbours.append((self._sample_seconds(samples[p]), first))
        out = np.zeros((len(anns), 2))
        for i, a in enumerate(anns):
            found = [(t, m[a.instance_token]) for t, m in neighbours if a.instance_token in m]
            if len(found) == 2:
                (ta, pa), (tb, pb) = found
            elif len(found) == 1:
                (ta, pa), (tb, pb) = sorted([found[0], (t0, center[i, :2])], key=lambda x: x[0])
            else:
                continue
            if tb - ta > 0:
                out[i] = (pb - pa) / (tb - ta)
        return out

    def _agent_frame(self, rec: SweepRecord, role: AgentRole, load_points: bool) -> AgentFrame:
        if load_points:
            points, dropped, clipped = read_lidar_bin_with_count(rec.path)
            self._count("nan_points", str(rec.path), dropped,
                        message=f"{rec.path}: {dropped} non-finite point rows dropped")
            self._count("intensity_out_of_range", str(rec.path), clipped,
                        message=f"{rec.path}: {clipped} point intensities outside 0-255 clipped into it")
        else:
            if not rec.path.is_file():
                raise DataFormatError(rec.path, "LiDAR sweep file does not exist")
            points = np.zeros((0, 4), np.float32)
        anns, world, keep = self._sample_boxes(rec.sample_token)
        boxes = world.transform(invert(rec.T_world_from_lidar), role.lidar_frame)
        tokens = [a.instance_token for a in anns]
        labels = ObjectLabels(boxes, spd_type=[a.category for a in anns],
                              class_name=[self.class_mapping.class_of(a.category) or "" for a in anns],
                              track_id=tokens, token=[a.token for a in anns])
        labels = labels.select(np.flatnonzero(keep & self.validity.in_square(boxes.center)))
        scene, _ = self._scene_of_sample[rec.sample_token]
        return AgentFrame(role, rec.sample_token if role is AgentRole.VEHICLE else rec.token, scene,
                          self._seconds(rec), points, rec.T_world_from_ego, rec.T_ego_from_lidar, labels, "")
