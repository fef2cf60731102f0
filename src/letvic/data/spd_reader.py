"""Native, lazy reader of a V2X-Seq-SPD root: ``SPDDataset[i]`` is a :class:`CooperativeFrame`.

The constructor reads only the three ``data_info.json`` files (and the split file when a split is
asked for); point clouds, calibrations and labels are read when a frame is requested, so a 100 GB
root opens in seconds. Frames are ordered by sequence id, then vehicle timestamp.

Frames and chains (REFERENCE section 4):

- vehicle: ``T_world_from_lidar = novatel_to_world @ lidar_to_novatel``;
- infrastructure: the virtual LiDAR's ``virtuallidar_to_world`` is its pose (``T_ego_from_lidar = I``);
- ``T_veh_from_inf = inv(T_world_from_veh_lidar) @ T_world_from_virtuallidar``, then the cooperative
  entry's ``system_error_offset`` (delta_x, delta_y) is added to its translation.

Ground truth is the cooperative label of the vehicle frame, boxes in "vehicle_lidar" at vehicle
time, whatever the latency. SPD labels have no velocity: it is derived per track id by a finite
difference of the box centres in the world between the neighbouring cooperative entries of the
same sequence (central where both neighbours have the track, one-sided where one has it, zero for a
track seen in one frame only), divided by the vehicle timestamp difference, then rotated into the
current vehicle LiDAR frame. It is therefore the object's own (ego-motion compensated) velocity.

Fallbacks, counted in :attr:`SPDDataset.stats` and logged once per kind: a missing infrastructure
frame (not in the infrastructure data_info, or before the start under latency) or file (point cloud,
calibration, label) gives ``infrastructure=None``; boxes with a zero or negative dimension, boxes no
road object or sensor produces (a side beyond ``MAX_BOX_LENGTH_M`` / ``MAX_BOX_HEIGHT_M``, a centre
beyond ``MAX_LABEL_RANGE_M`` / ``MAX_LABEL_ABS_Z_M`` of the LiDAR: ``implausible_boxes``) and boxes
of unmapped types are dropped; point rows with a non-finite field are dropped, intensities outside
0-255 clipped into it (``intensity_out_of_range``); an infrastructure sweep
taken more than ``NEGATIVE_LATENCY_WARN_S`` after its vehicle sweep (reversed timestamps) is counted
in ``negative_latency``. A missing or corrupt vehicle / cooperative file, malformed JSON anywhere, or
an index that contradicts itself raises :class:`DataFormatError` naming the file and the field: a
vehicle frame listed twice in the cooperative data_info, a cooperative entry whose
``vehicle_sequence`` is not its vehicle frame's ``sequence_id``, a split naming a sequence the
vehicle-side data_info does not have, a non-finite timestamp, a path field that is not a non-empty
string, or a pairing whose latency exceeds ``MAX_ABS_LATENCY_S`` (docs/data.md "Timestamps").
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from letvic.data.classes import MAX_BOX_HEIGHT_M, MAX_BOX_LENGTH_M, ClassMapping, plausible_size
from letvic.data.latency import (LatencyConvention, Pairing, PairingStatus, frame_interval_s, frames_at_interval,
                                 pair_sequence)
from letvic.data.pcd import read_pcd_with_count
from letvic.data.spd_calib import CalibKind, read_calibration, read_json
from letvic.data.spd_writer import COOPERATIVE_DIR, DATA_INFO, SIDE_DIRS, SPLIT_FILE
from letvic.data.sequence_access import SequenceAccess
from letvic.data.structures import AgentFrame, AgentRole, CooperativeFrame, ObjectLabels
from letvic.errors import ConfigError, DataFormatError
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import invert

logger = logging.getLogger("letvic.data")

_VEHICLE_REQUIRED = ("pointcloud_path", "calib_lidar_to_novatel_path", "calib_novatel_to_world_path",
                     "label_lidar_std_path", "pointcloud_timestamp", "frame_id", "sequence_id")
_INFRA_REQUIRED = ("pointcloud_path", "calib_virtuallidar_to_world_path", "label_lidar_std_path",
                   "pointcloud_timestamp", "frame_id", "sequence_id")
_COOP_REQUIRED = ("vehicle_frame", "infrastructure_frame", "vehicle_sequence")
#: parsed label files an SPDDataset keeps (least recently used out): every label file of a split of up to about
#: 2700 frames (vehicle, infrastructure and cooperative labels), a few KB each. Training reads each frame's
#: labels once per clip it falls in, and parsing them was a third of a clip's loading time.
_LABEL_CACHE_SIZE = 8192

#: a paired infrastructure sweep this much later than its vehicle sweep (s) is counted as reversed time
NEGATIVE_LATENCY_WARN_S: float = 0.1
#: a pairing whose latency (vehicle minus infrastructure timestamp) exceeds this in magnitude (s) is an error
MAX_ABS_LATENCY_S: float = 60.0
#: a system_error_offset component beyond this (m) is applied but counted (SPD's are a few metres at most)
LARGE_SYSTEM_ERROR_OFFSET_M: float = 20.0
#: a label box centre farther than this (m) from its LiDAR in x or y is no object a sensor saw (SPD's
#: LiDARs reach ~200 m; LET-VIC's ranges 100 m): the box is dropped and counted (``implausible_boxes``)
MAX_LABEL_RANGE_M: float = 1000.0
#: a label box centre farther than this (m) above or below its LiDAR likewise (roadside LiDARs are
#: mounted a few metres up; SPD's label z values lie within +-10 m)
MAX_LABEL_ABS_Z_M: float = 100.0


@dataclass
class ReaderStats:
    """Counted warnings of a dataset (each file / entry counted once, however often it is read).

    Attributes:
        missing_infrastructure_frames: distinct infrastructure frame ids that a cooperative entry
            asks for (at the requested delay) but the infrastructure data_info does not list, plus
            entries that name no infrastructure frame at all.
        latency_before_start: entries with no infrastructure frame because the delay reaches before
            the start of the sequence (DAIR: its valid range; LET-VIC: its first entry).
        missing_infrastructure_files: infrastructure frames listed but whose point cloud,
            calibration or label file does not exist.
        zero_size_boxes: label boxes dropped for a zero (or negative) dimension.
        unmapped_types: label boxes dropped because the class mapping does not map their type.
        nan_points: point rows dropped for a non-finite x, y, z or intensity (or one beyond 1e6 in magnitude).
        intensity_out_of_range: point rows kept whose finite intensity lay outside 0-255
            (``letvic.data.pcd.INTENSITY_RANGE``) and was clipped into it.
        implausible_boxes: label boxes dropped for a size no road object has or a centre no sensor
            reaches (``letvic.data.classes.plausible_boxes``).
        latency_rounded: sequences whose frame interval is not a divisor of the requested delay in
            milliseconds, so that the delay applied is the nearest whole frame (``letvic.data.latency``).
        negative_latency: entries whose infrastructure sweep is more than ``NEGATIVE_LATENCY_WARN_S``
            later than the vehicle sweep (a negative latency: reversed or shifted timestamps).
        non_increasing_timestamps: vehicle frames whose timestamp is not after the previous frame's of
            their sequence in frame-id order (the sequence is ordered by time).
        large_system_error_offsets: cooperative entries whose system_error_offset has a component beyond
            ``LARGE_SYSTEM_ERROR_OFFSET_M`` (applied as given).
    """

    missing_infrastructure_frames: int = 0
    latency_before_start: int = 0
    missing_infrastructure_files: int = 0
    zero_size_boxes: int = 0
    unmapped_types: int = 0
    nan_points: int = 0
    intensity_out_of_range: int = 0
    implausible_boxes: int = 0
    latency_rounded: int = 0
    negative_latency: int = 0
    non_increasing_timestamps: int = 0
    large_system_error_offsets: int = 0


@dataclass(frozen=True)
class AgentRecord:
    """One data_info row of a side, with paths resolved (nothing read yet).

    Attributes:
        role, frame_id, sequence_id: as in the data_info.
        timestamp: point-cloud timestamp in seconds.
        pointcloud: the PCD file.
        calib: per chain, the calibration file (vehicle: lidar_to_novatel, novatel_to_world;
            infrastructure: virtuallidar_to_world).
        label: the side's LiDAR label file.
        intersection_loc: free text.
        valid_ranges: infrastructure only: ``valid_frames_splits`` as inclusive (start, end) numbers.
    """

    role: AgentRole
    frame_id: str
    sequence_id: str
    timestamp: float
    pointcloud: Path
    calib: dict[CalibKind, Path]
    label: Path
    intersection_loc: str = ""
    valid_ranges: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class CooperativeEntry:
    """One cooperative data_info row after latency pairing.

    Attributes:
        vehicle_frame: vehicle frame id (the sample token).
        sequence_id: vehicle sequence id.
        synchronous_infrastructure_frame: the row's own infrastructure frame (latency 0), or None.
        infrastructure_frame: the frame used at the requested latency, or None.
        status: why ``infrastructure_frame`` is None (``OK`` otherwise).
        latency_frames: the delay k in frames applied to this entry's sequence.
        system_error_offset: (delta_x, delta_y) metres.
        label: the cooperative label file.
    """

    vehicle_frame: str
    sequence_id: str
    synchronous_infrastructure_frame: str | None
    infrastructure_frame: str | None
    status: PairingStatus
    latency_frames: int
    system_error_offset: tuple[float, float]
    label: Path


def _timestamp(value: Any, path: Path, fld: str) -> float:
    if isinstance(value, bool):
        raise DataFormatError(path, f"expected an integer-microsecond timestamp string, got {value!r}", field=fld)
    try:
        return int(str(value).strip()) / 1e6
    except (TypeError, ValueError):
        try:  # tolerate a float of microseconds
            out = float(value) / 1e6
        except (TypeError, ValueError, OverflowError):
            raise DataFormatError(path, f"expected an integer-microsecond timestamp string, got {value!r}",
                                  field=fld) from None
    if not np.isfinite(out):
        raise DataFormatError(path, f"expected a finite integer-microsecond timestamp, got {value!r}", field=fld)
    return out


def _as_float(value: Any, path: Path, fld: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise DataFormatError(path, f"expected a number, got {value!r}", field=fld) from None
    if not np.isfinite(out):
        raise DataFormatError(path, f"expected a finite number, got {value!r}", field=fld)
    return out


def _as_int(value: Any, default: int = 0) -> int:
    """An informational integer field (occluded / truncated state): ``default`` when it is not a number or
    does not fit an int64."""
    try:
        out = int(float(value))
    except (TypeError, ValueError, OverflowError):
        return default
    return out if -2**63 <= out < 2**63 else default


def _frame_id(value: Any) -> str | None:
    """Normalise a frame-id field: None / "" / "-1" mean no frame."""
    if value is None:
        return None
    text = str(value).strip()
    return None if text in ("", "-1", "None", "null") else text


def _make_read_only(labels: ObjectLabels) -> None:
    """Mark every array of ``labels`` (its boxes' included) read-only, in place."""
    for value in (*vars(labels).values(), *vars(labels.boxes).values()):
        if isinstance(value, np.ndarray):
            value.setflags(write=False)


class SPDDataset(SequenceAccess):
    """A V2X-Seq-SPD root (or a split of it) as an indexable sequence of cooperative frames.

    Args:
        root: the folder holding vehicle-side/, infrastructure-side/, cooperative/.
        split: "train", "val" or "test" to keep that split's sequences (from the split file's
            ``batch_split``); None keeps every cooperative entry.
        latency_frames: delay k in frames (>= 0).
        latency_ms: delay in milliseconds instead (converted per sequence, see ``letvic.data.latency``).
        latency_convention: DAIR or LETVIC pairing.
        class_mapping: SPD type -> class; unmapped types are dropped and counted.
        split_file: the split JSON; default ``root/cooperative-split-data-spd.json``.

    Raises:
        DataFormatError: a data_info / split file is missing or malformed (file and field named).
        ConfigError: an unknown split name, or both / negative latency arguments.
    """

    def __init__(
        self,
        root: str | Path,
        split: str | None = None,
        latency_frames: int = 0,
        latency_ms: float | None = None,
        latency_convention: LatencyConvention = LatencyConvention.LETVIC,
        class_mapping: ClassMapping = ClassMapping(),
        split_file: Path | None = None,
    ) -> None:
        self.root = Path(root)
        self.split = split
        self.latency_convention = LatencyConvention.parse(latency_convention) if isinstance(
            latency_convention, str) else latency_convention
        self.class_mapping = class_mapping
        self.stats = ReaderStats()
        if latency_ms is not None and latency_frames:
            raise ConfigError("give either latency_frames or latency_ms, not both")
        if latency_frames < 0 or (latency_ms is not None and latency_ms < 0):
            raise ConfigError(f"latency must be >= 0, got latency_frames={latency_frames}, latency_ms={latency_ms}")
        if not self.root.is_dir():
            raise DataFormatError(self.root, "dataset root is not a folder")
        self._seen: set[tuple[str, str]] = set()
        self._warned: set[str] = set()
        self._poses: dict[str, np.ndarray] = {}
        self._label_cache: OrderedDict[tuple[str, bool], ObjectLabels] = OrderedDict()
        self._calib_cache: dict[tuple[str, CalibKind], np.ndarray] = {}

        self._vehicle = self._read_side(AgentRole.VEHICLE)
        self._infra = self._read_side(AgentRole.INFRASTRUCTURE)
        rows = self._read_cooperative(self._sequence_filter(split, split_file))
        self._entries: list[CooperativeEntry] = []
        self._sequences: dict[str, list[int]] = {}
        by_sequence: dict[str, list] = {}
        for r in rows:
            by_sequence.setdefault(r[1], []).append(r)
        for seq_id in sorted(by_sequence):
            seq_rows = sorted(by_sequence[seq_id], key=lambda r: self._vehicle[r[0]].timestamp)
            self._check_time_order(seq_id, [r[0] for r in by_sequence[seq_id]])
            if latency_ms is not None:
                interval_s = frame_interval_s([self._vehicle[r[0]].timestamp for r in seq_rows])
                k, interval_ms = frames_at_interval(latency_ms, interval_s), 1000.0 * interval_s
                if abs(k * interval_ms - latency_ms) > 1.0:
                    self._count("latency_rounded", seq_id,
                                message=f"sequence {seq_id}: a latency of {latency_ms:g} ms is not a whole number of its "
                                        f"{interval_ms:.0f} ms frames; using {k} frame(s) = {k * interval_ms:.0f} ms")
            else:
                k = int(latency_frames)
            sync = [r[2] for r in seq_rows]
            known_sync = next((self._infra[f] for f in sync if f is not None and f in self._infra), None)
            pairings = pair_sequence(sync, k, self.latency_convention, self._infra,
                                     known_sync.valid_ranges if known_sync else ())
            self._sequences[seq_id] = []
            for j, ((vid, _, sync_id, offset, label), pairing) in enumerate(zip(seq_rows, pairings)):
                self._count_pairing(pairing, vid, self._wanted_frame(sync, j, k))
                self._check_latency(vid, pairing.infrastructure_frame)
                self._sequences[seq_id].append(len(self._entries))
                self._entries.append(CooperativeEntry(vid, seq_id, sync_id, pairing.infrastructure_frame,
                                                      pairing.status, k, offset, label))

    # ------------------------------------------------------------------ index files
    def _read_side(self, role: AgentRole) -> dict[str, AgentRecord]:
        side = self.root / SIDE_DIRS[role]
        path = side / DATA_INFO
        rows = read_json(path)
        if not isinstance(rows, list):
            raise DataFormatError(path, f"expected a JSON list of frame objects, got {type(rows).__name__}")
        required = _VEHICLE_REQUIRED if role is AgentRole.VEHICLE else _INFRA_REQUIRED
        # paths are relative to the side folder; tolerate ones that repeat the side folder's name
        prefix = SIDE_DIRS[role] + "/"
        out: dict[str, AgentRecord] = {}
        for i, row in enumerate(rows):
            if not isinstance(row, dict):
                raise DataFormatError(path, "expected a JSON object", field=f"[{i}]")
            for key in required:
                if key not in row:
                    raise DataFormatError(path, "missing key", field=f"[{i}].{key}")
                if key.endswith("_path") and (not isinstance(row[key], str) or not row[key].strip()):
                    raise DataFormatError(path, f"expected a relative file path, got {row[key]!r}",
                                          field=f"[{i}].{key}")

            def resolve(key: str, row: dict = row) -> Path:
                rel = str(row[key])
                return self.root / rel if rel.startswith(prefix) else side / rel

            if role is AgentRole.VEHICLE:
                calib = {CalibKind.LIDAR_TO_NOVATEL: resolve("calib_lidar_to_novatel_path"),
                         CalibKind.NOVATEL_TO_WORLD: resolve("calib_novatel_to_world_path")}
                ranges: tuple[tuple[int, int], ...] = ()
            else:
                calib = {CalibKind.VIRTUALLIDAR_TO_WORLD: resolve("calib_virtuallidar_to_world_path")}
                ranges = self._valid_ranges(row.get("valid_frames_splits"), path, i)
            fid = str(row["frame_id"])
            if fid in out:
                raise DataFormatError(path, f"frame id {fid} appears twice", field=f"[{i}].frame_id")
            out[fid] = AgentRecord(
                role=role, frame_id=fid, sequence_id=str(row["sequence_id"]),
                timestamp=_timestamp(row["pointcloud_timestamp"], path, f"[{i}].pointcloud_timestamp"),
                pointcloud=resolve("pointcloud_path"), calib=calib, label=resolve("label_lidar_std_path"),
                intersection_loc=str(row.get("intersection_loc", "")), valid_ranges=ranges,
            )
        return out

    @staticmethod
    def _valid_ranges(value: Any, path: Path, i: int) -> tuple[tuple[int, int], ...]:
        if value is None:
            return ()
        try:
            return tuple((int(s["start_frame_id"]), int(s["end_frame_id"])) for s in value)
        except (TypeError, KeyError, ValueError):
            raise DataFormatError(path, "expected a list of {start_frame_id, end_frame_id}",
                                  field=f"[{i}].valid_frames_splits") from None

    def _sequence_filter(self, split: str | None, split_file: Path | None) -> set[str] | None:
        if split is None:
            return None
        if split not in ("train", "val", "test"):
            raise ConfigError(f"unknown split {split!r}; expected one of train, val, test")
        path = Path(split_file) if split_file is not None else self.root / SPLIT_FILE
        obj = read_json(path)
        try:
            seqs = obj["batch_split"][split]
        except (TypeError, KeyError):
            raise DataFormatError(path, f"missing the list of {split} sequence ids",
                                  field=f"batch_split.{split}") from None
        if not isinstance(seqs, list):
            raise DataFormatError(path, "expected a list of sequence ids", field=f"batch_split.{split}")
        known = {rec.sequence_id for rec in self._vehicle.values()}
        unknown = sorted({str(s) for s in seqs} - known)
        if unknown:
            raise DataFormatError(path, f"names sequence(s) {unknown[:5]} that vehicle-side/{DATA_INFO} does not have",
                                  field=f"batch_split.{split}")
        return {str(s) for s in seqs}

    def _read_cooperative(self, keep: set[str] | None) -> list[tuple[str, str, str | None, tuple[float, float], Path]]:
        path = self.root / COOPERATIVE_DIR / DATA_INFO
        rows = read_json(path)
        if not isinstance(rows, list):
            raise DataFormatError(path, f"expected a JSON list of pair objects, got {type(rows).__name__}")
        out = []
        first_row: dict[str, int] = {}
        for i, row in enumerate(rows):
            if not isinstance(row, dict):
                raise DataFormatError(path, "expected a JSON object", field=f"[{i}]")
            for key in _COOP_REQUIRED:
                if key not in row:
                    raise DataFormatError(path, "missing key", field=f"[{i}].{key}")
                value = row[key]
                if isinstance(value, bool) or not isinstance(value, (str, int, type(None))) or (
                        value is None and key != "infrastructure_frame"):
                    raise DataFormatError(path, f"expected an id string, got {value!r}", field=f"[{i}].{key}")
            seq = str(row["vehicle_sequence"])
            vid = str(row["vehicle_frame"])
            if vid in first_row:
                raise DataFormatError(path, f"vehicle frame {vid} is listed twice (entries [{first_row[vid]}] and [{i}])",
                                      field=f"[{i}].vehicle_frame")
            first_row[vid] = i
            # checked whatever the split: a frame whose sequence disagrees would leak into another split
            if vid in self._vehicle and self._vehicle[vid].sequence_id != seq:
                raise DataFormatError(path, f"vehicle_sequence {seq} disagrees with vehicle-side/{DATA_INFO}, which puts "
                                      f"frame {vid} in sequence {self._vehicle[vid].sequence_id}",
                                      field=f"[{i}].vehicle_sequence")
            if keep is not None and seq not in keep:
                continue
            if vid not in self._vehicle:
                raise DataFormatError(path, f"vehicle frame {vid} is not in vehicle-side/{DATA_INFO}",
                                      field=f"[{i}].vehicle_frame")
            off = row.get("system_error_offset") or {}
            if not isinstance(off, dict):
                raise DataFormatError(path, "expected {delta_x, delta_y}", field=f"[{i}].system_error_offset")
            offset = (_as_float(off.get("delta_x", 0.0), path, f"[{i}].system_error_offset.delta_x"),
                      _as_float(off.get("delta_y", 0.0), path, f"[{i}].system_error_offset.delta_y"))
            if max(abs(offset[0]), abs(offset[1])) > LARGE_SYSTEM_ERROR_OFFSET_M:
                self._count("large_system_error_offsets", vid,
                            message=f"{path}: entry [{i}] (vehicle frame {vid}) has a system_error_offset of "
                                    f"({offset[0]:g}, {offset[1]:g}) m, beyond {LARGE_SYSTEM_ERROR_OFFSET_M:g} m; applied as given")
            label = self.root / COOPERATIVE_DIR / "label" / f"{vid}.json"
            out.append((vid, seq, _frame_id(row["infrastructure_frame"]), offset, label))
        return out

    def _check_time_order(self, seq_id: str, vehicle_frames: list[str]) -> None:
        """Count vehicle frames whose timestamp is not after the previous frame's in frame-id order: the
        reader orders a sequence by time, so such a frame moves (or, with an equal timestamp, gets no
        velocity from that neighbour)."""
        by_id = sorted(vehicle_frames, key=lambda f: (len(f), f))
        for before, frame in zip(by_id, by_id[1:]):
            t0, t1 = self._vehicle[before].timestamp, self._vehicle[frame].timestamp
            if t1 <= t0:
                self._count("non_increasing_timestamps", frame,
                            message=f"sequence {seq_id}: vehicle frame {frame} has timestamp {t1:.6f} s, not after "
                                    f"frame {before}'s {t0:.6f} s; frames are ordered by time")

    def _check_latency(self, vehicle_frame: str, infrastructure_frame: str | None) -> None:
        """Refuse an absurd latency, count a reversed one (docs/data.md "Timestamps")."""
        inf = self._infra.get(infrastructure_frame) if infrastructure_frame is not None else None
        if inf is None:
            return
        latency = self._vehicle[vehicle_frame].timestamp - inf.timestamp
        if abs(latency) > MAX_ABS_LATENCY_S:
            raise DataFormatError(self.root / COOPERATIVE_DIR / DATA_INFO,
                                  f"vehicle frame {vehicle_frame} pairs with infrastructure frame {infrastructure_frame} "
                                  f"{latency:.6g} s apart (|latency| must be <= {MAX_ABS_LATENCY_S:g} s); check the "
                                  "pointcloud_timestamp of both data_info files", field="pointcloud_timestamp")
        if latency < -NEGATIVE_LATENCY_WARN_S:
            self._count("negative_latency", vehicle_frame,
                        message=f"vehicle frame {vehicle_frame}: infrastructure frame {infrastructure_frame} is "
                                f"{-latency:.3f} s later than it (a negative latency; reversed timestamps?)")

    def _wanted_frame(self, sync: list[str | None], j: int, k: int) -> str | None:
        """The infrastructure frame id entry j asks for at delay k (for counting a missing one)."""
        if self.latency_convention is LatencyConvention.LETVIC:
            return sync[j - k] if j - k >= 0 else None
        return None if sync[j] is None else f"{int(sync[j]) - k:0{len(sync[j])}d}"

    # ------------------------------------------------------------------ counted warnings
    def _count(self, kind: str, key: str, n: int = 1, message: str = "") -> None:
        if n <= 0 or (kind, key) in self._seen:
            return
        self._seen.add((kind, key))
        setattr(self.stats, kind, getattr(self.stats, kind) + n)
        if kind not in self._warned:
            self._warned.add(kind)
            logger.warning("%s: %s (further cases are only counted in SPDDataset.stats.%s)",
                           self.root, message or kind.replace("_", " "), kind)

    def _count_pairing(self, pairing: Pairing, vehicle_frame: str, wanted: str | None) -> None:
        if pairing.status is PairingStatus.MISSING_FRAME:
            self._count("missing_infrastructure_frames", wanted or f"veh:{vehicle_frame}",
                        message=f"vehicle frame {vehicle_frame}: infrastructure frame {wanted or '(none)'} is not in "
                                "the infrastructure data_info; using vehicle only")
        elif pairing.status is PairingStatus.BEFORE_START:
            self._count("latency_before_start", vehicle_frame,
                        message=f"vehicle frame {vehicle_frame}: the delayed infrastructure frame would precede "
                                "the sequence start; using vehicle only")

    # ------------------------------------------------------------------ public API
    @property
    def entries(self) -> list[CooperativeEntry]:
        """The cooperative entries in dataset order (after latency pairing)."""
        return list(self._entries)

    def get(self, index: int, load_points: bool = True) -> CooperativeFrame:
        """The cooperative frame at ``index``.

        Args:
            index: dataset position (negative counts from the end).
            load_points: False skips the PCD files: both agents get (0, 4) points, but poses, labels,
                latency and GT are complete (fast GT access for evaluation).
        """
        entry = self._entries[self._position(index)]
        vehicle = self.vehicle_frame(entry.vehicle_frame, load_points)
        infra = None
        if entry.infrastructure_frame is not None:
            infra = self.infrastructure_frame(entry.infrastructure_frame, load_points)
        T_veh_from_inf = None
        latency_s = 0.0
        if infra is not None:
            T_veh_from_inf = invert(vehicle.T_world_from_lidar) @ infra.T_world_from_lidar
            T_veh_from_inf[0, 3] += entry.system_error_offset[0]
            T_veh_from_inf[1, 3] += entry.system_error_offset[1]
            latency_s = float(vehicle.timestamp - infra.timestamp)
        return CooperativeFrame(vehicle=vehicle, infrastructure=infra, T_veh_from_inf=T_veh_from_inf,
                                latency_s=latency_s, gt=self.ground_truth(index),
                                latency_frames=entry.latency_frames, system_error_offset=entry.system_error_offset)

    def vehicle_frame(self, frame_id: str, load_points: bool = True) -> AgentFrame:
        """The vehicle sweep ``frame_id`` (errors on any missing or corrupt file)."""
        rec = self._vehicle[frame_id]
        return self._agent_frame(rec, load_points)

    def infrastructure_frame(self, frame_id: str, load_points: bool = True) -> AgentFrame | None:
        """The infrastructure sweep ``frame_id``, or None (counted) when it or one of its files is missing."""
        rec = self._infra.get(frame_id)
        if rec is None:
            self._count("missing_infrastructure_frames", frame_id,
                        message=f"infrastructure frame {frame_id} is not in the infrastructure data_info")
            return None
        missing = [p for p in (rec.pointcloud, *rec.calib.values(), rec.label) if not p.is_file()]
        if missing:
            self._count("missing_infrastructure_files", frame_id,
                        message=f"infrastructure frame {frame_id}: file {missing[0]} is missing; using vehicle only")
            return None
        return self._agent_frame(rec, load_points)

    def ground_truth(self, index: int) -> ObjectLabels:
        """Cooperative GT of entry ``index``: boxes in "vehicle_lidar" at vehicle time, velocity derived."""
        index %= len(self)
        entry = self._entries[index]
        labels = self._cooperative_labels(entry)
        if len(labels) == 0:
            return labels
        seq = self._sequences[entry.sequence_id]
        pos = index - seq[0]  # a sequence's entries are contiguous in dataset order
        t0 = self._vehicle[entry.vehicle_frame].timestamp
        T_world_from_lidar = self._pose(entry.vehicle_frame)
        here = labels.boxes.transform(T_world_from_lidar, "world").center[:, :2]
        neighbours = []
        for p in (pos - 1, pos + 1):
            if 0 <= p < len(seq):
                e = self._entries[seq[p]]
                lab = self._cooperative_labels(e)
                world = lab.boxes.transform(self._pose(e.vehicle_frame), "world").center[:, :2]
                first: dict[str, int] = {}
                for j, tid in enumerate(lab.track_id):
                    first.setdefault(str(tid), j)
                neighbours.append((self._vehicle[e.vehicle_frame].timestamp, world, first))
        velocity_world = np.zeros((len(labels), 2))
        for i, tid in enumerate(labels.track_id):
            found = [(t, w[m[str(tid)]]) for t, w, m in neighbours if str(tid) in m]
            if len(found) == 2:
                (ta, pa), (tb, pb) = found
            elif len(found) == 1:
                (ta, pa), (tb, pb) = sorted([found[0], (t0, here[i])], key=lambda x: x[0])
            else:
                continue
            if tb - ta > 0:
                velocity_world[i] = (pb - pa) / (tb - ta)
        R_lidar_from_world = T_world_from_lidar[:3, :3].T
        v3 = np.concatenate([velocity_world, np.zeros((len(labels), 1))], axis=1) @ R_lidar_from_world.T
        b = labels.boxes
        boxes = Boxes3D(b.center, b.size, b.yaw, v3[:, :2], b.frame)
        return ObjectLabels(boxes, labels.spd_type, labels.class_name, labels.track_id, labels.token,
                            labels.occluded_state, labels.truncated_state, labels.from_side,
                            labels.veh_track_id, labels.inf_track_id)

    # ------------------------------------------------------------------ file reading
    def _pose(self, vehicle_frame: str) -> np.ndarray:
        T = self._poses.get(vehicle_frame)
        if T is None:
            rec = self._vehicle[vehicle_frame]
            T = (self._calibration(rec.calib[CalibKind.NOVATEL_TO_WORLD], CalibKind.NOVATEL_TO_WORLD)
                 @ self._calibration(rec.calib[CalibKind.LIDAR_TO_NOVATEL], CalibKind.LIDAR_TO_NOVATEL))
            self._poses[vehicle_frame] = T
        return T

    def _calibration(self, path: Path, kind: CalibKind) -> np.ndarray:
        """:func:`read_calibration`, parsed once per file (a copy each call: callers may change it)."""
        key = (str(path), kind)
        T = self._calib_cache.get(key)
        if T is None:
            T = self._calib_cache[key] = read_calibration(path, kind)
        return T.copy()

    def _labels(self, path: Path, frame: str, cooperative: bool) -> ObjectLabels:
        """:meth:`_read_labels`, kept for the next read of the file (LRU of ``_LABEL_CACHE_SIZE`` files).
        Every array of the labels returned is read-only: they are shared by all reads of the file."""
        key = (str(path), cooperative)
        labels = self._label_cache.get(key)
        if labels is None:
            labels = self._read_labels(path, frame, cooperative)
            _make_read_only(labels)
            self._label_cache[key] = labels
            if len(self._label_cache) > _LABEL_CACHE_SIZE:
                self._label_cache.popitem(last=False)
        else:
            self._label_cache.move_to_end(key)
        return labels

    def _cooperative_labels(self, entry: CooperativeEntry) -> ObjectLabels:
        return self._labels(entry.label, "vehicle_lidar", cooperative=True)

    def _agent_frame(self, rec: AgentRecord, load_points: bool) -> AgentFrame:
        if load_points:
            points, dropped, clipped = read_pcd_with_count(rec.pointcloud)
            self._count("nan_points", str(rec.pointcloud), dropped,
                        message=f"{rec.pointcloud}: {dropped} non-finite point rows dropped")
            self._count("intensity_out_of_range", str(rec.pointcloud), clipped,
                        message=f"{rec.pointcloud}: {clipped} point intensities outside 0-255 clipped into it")
        else:
            if not rec.pointcloud.is_file():
                raise DataFormatError(rec.pointcloud, "point-cloud file does not exist")
            points = np.zeros((0, 4), np.float32)
        if rec.role is AgentRole.VEHICLE:
            T_world_from_ego = self._calibration(rec.calib[CalibKind.NOVATEL_TO_WORLD], CalibKind.NOVATEL_TO_WORLD)
            T_ego_from_lidar = self._calibration(rec.calib[CalibKind.LIDAR_TO_NOVATEL], CalibKind.LIDAR_TO_NOVATEL)
            self._poses[rec.frame_id] = T_world_from_ego @ T_ego_from_lidar
        else:
            T_world_from_ego = self._calibration(rec.calib[CalibKind.VIRTUALLIDAR_TO_WORLD],
                                                 CalibKind.VIRTUALLIDAR_TO_WORLD)
            T_ego_from_lidar = np.eye(4)
        labels = self._labels(rec.label, rec.role.lidar_frame, cooperative=False)
        return AgentFrame(rec.role, rec.frame_id, rec.sequence_id, rec.timestamp, points, T_world_from_ego,
                          T_ego_from_lidar, labels, rec.intersection_loc)

    def _read_labels(self, path: Path, frame: str, cooperative: bool) -> ObjectLabels:
        """Parse an SPD label file; drops (and counts) zero-size, implausible and unmapped boxes."""
        objs = read_json(path)
        if not isinstance(objs, list):
            raise DataFormatError(path, f"expected a JSON list of label objects, got {type(objs).__name__}")
        center, size, yaw, cols = [], [], [], {k: [] for k in (
            "spd_type", "class_name", "track_id", "token", "occluded_state", "truncated_state",
            "from_side", "veh_track_id", "inf_track_id")}
        zero = unmapped = 0
        implausible: list[str] = []
        for i, obj in enumerate(objs):
            if not isinstance(obj, dict):
                raise DataFormatError(path, "expected a JSON object", field=f"[{i}]")
            for key in ("type", "3d_dimensions", "3d_location", "rotation"):
                if key not in obj:
                    raise DataFormatError(path, "missing key", field=f"[{i}].{key}")
            dims, loc = obj["3d_dimensions"], obj["3d_location"]
            if not isinstance(dims, dict) or not isinstance(loc, dict):
                raise DataFormatError(path, "expected {h, w, l} and {x, y, z} objects",
                                      field=f"[{i}].3d_dimensions" if not isinstance(dims, dict) else f"[{i}].3d_location")
            for key, src in (("h", dims), ("w", dims), ("l", dims), ("x", loc), ("y", loc), ("z", loc)):
                if key not in src:
                    parent = "3d_dimensions" if src is dims else "3d_location"
                    raise DataFormatError(path, "missing key", field=f"[{i}].{parent}.{key}")
            lwh = [_as_float(dims[k], path, f"[{i}].3d_dimensions.{k}") for k in ("l", "w", "h")]
            xyz = [_as_float(loc[k], path, f"[{i}].3d_location.{k}") for k in ("x", "y", "z")]
            rot = _as_float(obj["rotation"], path, f"[{i}].rotation")
            spd_type = str(obj["type"])
            cls = self.class_mapping.class_of(spd_type)
            if min(lwh) <= 0:
                zero += 1
                continue
            if not plausible_size(lwh)[0] or max(abs(xyz[0]), abs(xyz[1])) > MAX_LABEL_RANGE_M or \
                    abs(xyz[2]) > MAX_LABEL_ABS_Z_M:
                implausible.append(f"[{i}] (l, w, h) = ({lwh[0]:g}, {lwh[1]:g}, {lwh[2]:g}) m at "
                                   f"({xyz[0]:g}, {xyz[1]:g}, {xyz[2]:g}) m")
                continue
            if cls is None:
                unmapped += 1
                continue
            center.append(xyz)
            size.append(lwh)
            yaw.append(rot)
            cols["spd_type"].append(spd_type)
            cols["class_name"].append(cls)
            cols["track_id"].append(str(obj.get("track_id", "")))
            cols["token"].append(str(obj.get("token", "")))
            cols["occluded_state"].append(_as_int(obj.get("occluded_state", 0)))
            cols["truncated_state"].append(_as_int(obj.get("truncated_state", 0)))
            cols["from_side"].append(str(obj.get("from_side", "")) if cooperative else "")
            cols["veh_track_id"].append(str(obj.get("veh_track_id", "-1")) if cooperative else "-1")
            cols["inf_track_id"].append(str(obj.get("inf_track_id", "-1")) if cooperative else "-1")
        self._count("zero_size_boxes", str(path), zero, message=f"{path}: {zero} boxes with a zero dimension dropped")
        self._count("implausible_boxes", str(path), len(implausible),
                    message=f"{path}: {len(implausible)} boxes dropped whose size exceeds {MAX_BOX_LENGTH_M:g} m "
                            f"(l, w) / {MAX_BOX_HEIGHT_M:g} m (h) or whose centre lies beyond {MAX_LABEL_RANGE_M:g} m "
                            f"(x, y) / {MAX_LABEL_ABS_Z_M:g} m (z) of the LiDAR, first "
                            f"{implausible[0] if implausible else ''}")
        self._count("unmapped_types", str(path), unmapped,
                    message=f"{path}: {unmapped} boxes of types the class mapping does not map dropped")
        if not center:
            return ObjectLabels.empty(frame)
        boxes = Boxes3D(np.array(center), np.array(size), np.array(yaw), None, frame)
        return ObjectLabels(boxes, **{k: np.array(v, dtype=object if k not in ("occluded_state", "truncated_state")
                                                  else np.int64) for k, v in cols.items()})
