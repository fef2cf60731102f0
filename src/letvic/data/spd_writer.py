"""Write a V2X-Seq-SPD root from :class:`SequenceRecord` s, in exactly the dataset's on-disk layout.

The simulator and the tests produce datasets through this writer, and :class:`letvic.data.spd_reader.SPDDataset`
reads them back like the real set. Layout written (REFERENCE section 4)::

    ROOT/
      vehicle-side/        data_info.json, velodyne/{id}.pcd,
                           calib/lidar_to_novatel/{id}.json, calib/novatel_to_world/{id}.json,
                           label/lidar/{id}.json
      infrastructure-side/ data_info.json, velodyne/{id}.pcd,
                           calib/virtuallidar_to_world/{id}.json, label/virtuallidar/{id}.json
      cooperative/         data_info.json, label/{vehicle_frame_id}.json
      cooperative-split-data-spd.json

letvic is LiDAR-only: the data_info rows carry every key of the real files, but the image, camera
intrinsic, LiDAR-to-camera and camera-label paths point to files that are not written. Velocity is
not an SPD label field and is not written (the reader derives it from the track ids). Timestamps are
written as integer-microsecond strings; every float at the fixed precision of
:mod:`letvic.data.precision` (metres to 1e-6, radians to 1e-9, rotation entries to 1e-10, PCD points
on a 1e-5 m grid), so that a root written twice, on any CPU, has the same bytes. A pair whose
``infrastructure_frame_id`` names a frame that is not among the record's infrastructure frames is
written as is: that is how a dropped infrastructure frame looks in the real data, and the reader
falls back to vehicle-only for it.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Any

from letvic.data.pcd import PCD_ENCODINGS, write_pcd
from letvic.data.precision import ANGLE_DECIMALS, LENGTH_DECIMALS, fixed_array, fixed_list
from letvic.data.spd_calib import CalibKind, write_calibration, write_json
from letvic.data.structures import AgentFrame, AgentRole, CooperativePair, DatasetSplit, ObjectLabels, SequenceRecord
from letvic.geometry.transforms import invert

#: Side folders under the root.
SIDE_DIRS: dict[AgentRole, str] = {AgentRole.VEHICLE: "vehicle-side", AgentRole.INFRASTRUCTURE: "infrastructure-side"}
COOPERATIVE_DIR = "cooperative"
SPLIT_FILE = "cooperative-split-data-spd.json"
DATA_INFO = "data_info.json"
#: Folder of each side's own LiDAR labels under ``<side>/``.
LABEL_DIRS: dict[AgentRole, str] = {AgentRole.VEHICLE: "label/lidar", AgentRole.INFRASTRUCTURE: "label/virtuallidar"}


def timestamp_to_spd(seconds: float) -> str:
    """SPD timestamp string: integer microseconds ("1626155123881356")."""
    return str(int(round(float(seconds) * 1e6)))


def _frame_num(frame_id: str) -> int:
    try:
        return int(frame_id)
    except ValueError:
        raise ValueError(f"SPD frame ids are digit strings, got {frame_id!r}") from None


def _labels_in_lidar(labels: ObjectLabels, frame: AgentFrame) -> ObjectLabels:
    """The labels with boxes in the agent's LiDAR frame (world boxes are moved there)."""
    lidar = frame.role.lidar_frame
    if labels.boxes.frame == lidar:
        return labels
    if labels.boxes.frame == "world":
        return labels.transform(invert(frame.T_world_from_lidar), lidar)
    raise ValueError(f"{frame.role.value} frame {frame.frame_id}: labels are in {labels.boxes.frame!r}; "
                     f"expected {lidar!r} or 'world'")


def label_objects(labels: ObjectLabels) -> list[dict[str, Any]]:
    """SPD label objects (the common fields) of labels whose boxes are in a LiDAR frame.

    Centres and dimensions (metres) are rounded to 1e-6 m, the yaw (radians) to 1e-9 rad
    (:mod:`letvic.data.precision`).
    """
    b = labels.boxes
    sizes = fixed_array(b.size, LENGTH_DECIMALS).tolist()
    centers = fixed_array(b.center, LENGTH_DECIMALS).tolist()
    yaws = fixed_array(b.yaw, ANGLE_DECIMALS).tolist()
    out = []
    for i in range(len(labels)):
        length, width, height = sizes[i]
        x, y, z = centers[i]
        out.append({
            "token": str(labels.token[i]),
            "type": str(labels.spd_type[i]),
            "track_id": str(labels.track_id[i]),
            "truncated_state": int(labels.truncated_state[i]),
            "occluded_state": int(labels.occluded_state[i]),
            "alpha": 0.0,
            "2d_box": {"xmin": 0.0, "ymin": 0.0, "xmax": 0.0, "ymax": 0.0},
            "3d_dimensions": {"h": height, "w": width, "l": length},
            "3d_location": {"x": x, "y": y, "z": z},
            "rotation": yaws[i],
        })
    return out


def _valid_splits(frame_ids: list[str]) -> list[dict[str, str]]:
    """Runs of consecutive frame ids, SPD's ``valid_frames_splits``."""
    nums = sorted(_frame_num(f) for f in frame_ids)
    runs: list[dict[str, str]] = []
    for n in nums:
        if runs and n == int(runs[-1]["end_frame_id"]) + 1:
            runs[-1]["end_frame_id"] = f"{n:06d}"
        else:
            runs.append({"start_frame_id": f"{n:06d}", "end_frame_id": f"{n:06d}"})
    return runs


class SPDWriter:
    """Streams sequences into an SPD root; ``finish`` writes the index files.

    Usage::

        with SPDWriter(root) as writer:
            for record in records:
                writer.add_sequence(record)
            writer.finish(DatasetSplit(train=[...], val=[...]))

    ``add_sequence`` writes the point clouds, calibrations and labels of a sequence immediately, so
    memory stays bounded by one sequence; only the small data_info rows are kept until ``finish``.
    Leaving the ``with`` block on an exception does not call ``finish`` (no index files: the root is
    visibly incomplete); leaving it normally without ``finish`` is allowed and also writes no index.

    Args:
        root: the dataset root (created).
        pcd_encoding: "ascii", "binary" or "binary_compressed".
    """

    def __init__(self, root: str | Path, pcd_encoding: str = "binary") -> None:
        if pcd_encoding not in PCD_ENCODINGS:
            raise ValueError(f"unknown PCD encoding {pcd_encoding!r}; expected one of {PCD_ENCODINGS}")
        self.root = Path(root)
        self.pcd_encoding = pcd_encoding
        self._rows: dict[AgentRole, list[dict[str, Any]]] = {AgentRole.VEHICLE: [], AgentRole.INFRASTRUCTURE: []}
        self._coop_rows: list[dict[str, Any]] = []
        self._seen: dict[AgentRole, set[str]] = {AgentRole.VEHICLE: set(), AgentRole.INFRASTRUCTURE: set()}
        self._sequence_frames: dict[str, dict[str, list[str]]] = {}
        self._finished = False
        self.root.mkdir(parents=True, exist_ok=True)

    def __enter__(self) -> SPDWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        return None

    # ----------------------------------------------------------------------------------------------
    def add_sequence(self, seq: SequenceRecord) -> None:
        """Write one sequence's PCDs, calibrations and labels now.

        Raises:
            ValueError: a frame id already written on that side, a sequence id already added, a pair
                whose vehicle frame is not in ``seq.vehicle_frames``, or labels in an unknown frame.
        """
        if self._finished:
            raise ValueError("SPDWriter.add_sequence called after finish")
        if seq.sequence_id in self._sequence_frames:
            raise ValueError(f"sequence {seq.sequence_id} was already added")
        vehicle_by_id = {f.frame_id: f for f in seq.vehicle_frames}
        inf_by_id = {f.frame_id: f for f in seq.infrastructure_frames}
        for frames, role in ((seq.vehicle_frames, AgentRole.VEHICLE), (seq.infrastructure_frames, AgentRole.INFRASTRUCTURE)):
            ids = [f.frame_id for f in frames]
            if len(set(ids)) != len(ids):
                raise ValueError(f"sequence {seq.sequence_id}: duplicate {role.value} frame ids")
            clash = sorted(self._seen[role].intersection(ids))
            if clash:
                raise ValueError(f"sequence {seq.sequence_id}: {role.value} frame ids {clash[:5]} already written "
                                 "(frame ids are unique per side across the dataset)")
        for pair in seq.pairs:
            if pair.vehicle_frame_id not in vehicle_by_id:
                raise ValueError(f"sequence {seq.sequence_id}: pair names vehicle frame {pair.vehicle_frame_id} "
                                 "which is not among the sequence's vehicle frames")

        self._write_side(seq.vehicle_frames, AgentRole.VEHICLE, seq.sequence_id)
        self._write_side(seq.infrastructure_frames, AgentRole.INFRASTRUCTURE, seq.infrastructure_sequence_id)
        for pair in seq.pairs:
            self._write_pair(pair, seq, vehicle_by_id[pair.vehicle_frame_id], inf_by_id)
        self._sequence_frames[seq.sequence_id] = {
            "vehicle": [f.frame_id for f in seq.vehicle_frames],
            "infrastructure": [f.frame_id for f in seq.infrastructure_frames],
            "cooperative": [p.vehicle_frame_id for p in seq.pairs],
        }

    def _write_side(self, frames: list[AgentFrame], role: AgentRole, sequence_id: str) -> None:
        side = self.root / SIDE_DIRS[role]
        ids = [f.frame_id for f in frames]
        nums = [_frame_num(i) for i in ids]
        for frame in frames:
            if frame.role is not role:
                raise ValueError(f"frame {frame.frame_id} has role {frame.role.value}; expected {role.value}")
            fid = frame.frame_id
            pcd_rel = f"velodyne/{fid}.pcd"
            label_rel = f"{LABEL_DIRS[role]}/{fid}.json"
            write_pcd(side / pcd_rel, frame.points, self.pcd_encoding)
            write_json(side / label_rel, label_objects(_labels_in_lidar(frame.labels, frame)))
            ts = timestamp_to_spd(frame.timestamp)
            common = {
                "image_path": f"image/{fid}.jpg",
                "pointcloud_path": pcd_rel,
                "calib_camera_intrinsic_path": f"calib/camera_intrinsic/{fid}.json",
            }
            if role is AgentRole.VEHICLE:
                l2n_rel = f"calib/lidar_to_novatel/{fid}.json"
                n2w_rel = f"calib/novatel_to_world/{fid}.json"
                write_calibration(side / l2n_rel, frame.T_ego_from_lidar, CalibKind.LIDAR_TO_NOVATEL)
                write_calibration(side / n2w_rel, frame.T_world_from_ego, CalibKind.NOVATEL_TO_WORLD)
                row = {
                    **common,
                    "calib_lidar_to_camera_path": f"calib/lidar_to_camera/{fid}.json",
                    "calib_lidar_to_novatel_path": l2n_rel,
                    "calib_novatel_to_world_path": n2w_rel,
                    "label_camera_std_path": f"label/camera/{fid}.json",
                    "label_lidar_std_path": label_rel,
                    "intersection_loc": frame.intersection_loc,
                    "image_timestamp": ts,
                    "pointcloud_timestamp": ts,
                    "frame_id": fid,
                    "start_frame_id": f"{min(nums):06d}",
                    "end_frame_id": f"{max(nums):06d}",
                    "num_frames": str(len(frames)),
                    "sequence_id": sequence_id,
                }
            else:
                v2w_rel = f"calib/virtuallidar_to_world/{fid}.json"
                write_calibration(side / v2w_rel, frame.T_world_from_lidar, CalibKind.VIRTUALLIDAR_TO_WORLD)
                row = {
                    **common,
                    "calib_virtuallidar_to_camera_path": f"calib/virtuallidar_to_camera/{fid}.json",
                    "calib_virtuallidar_to_world_path": v2w_rel,
                    "label_camera_std_path": f"label/camera/{fid}.json",
                    "label_lidar_std_path": label_rel,
                    "intersection_loc": frame.intersection_loc,
                    "camera_ip": "",
                    "camera_id": "",
                    "lidar_id": "",
                    "image_timestamp": ts,
                    "pointcloud_timestamp": ts,
                    "frame_id": fid,
                    "valid_frames_splits": _valid_splits(ids),
                    "num_frames": str(len(frames)),
                    "sequence_id": sequence_id,
                }
            self._rows[role].append(row)
            self._seen[role].add(fid)

    def _write_pair(self, pair: CooperativePair, seq: SequenceRecord, vehicle: AgentFrame,
                    inf_by_id: dict[str, AgentFrame]) -> None:
        inf_id = pair.infrastructure_frame_id
        infra = inf_by_id.get(inf_id) if inf_id is not None else None
        dx, dy = fixed_list(pair.system_error_offset, LENGTH_DECIMALS)  # metres
        self._coop_rows.append({
            "vehicle_frame": vehicle.frame_id,
            "infrastructure_frame": inf_id if inf_id is not None else "",
            "vehicle_sequence": seq.sequence_id,
            "infrastructure_sequence": seq.infrastructure_sequence_id,
            "system_error_offset": {"delta_x": dx, "delta_y": dy},
        })
        labels = _labels_in_lidar(pair.labels, vehicle)
        veh_tokens = dict(zip(vehicle.labels.track_id, vehicle.labels.token))
        inf_tokens = dict(zip(infra.labels.track_id, infra.labels.token)) if infra is not None else {}
        objects = label_objects(labels)
        veh_ts = timestamp_to_spd(vehicle.timestamp)
        inf_ts = timestamp_to_spd(infra.timestamp) if infra is not None else "-1"
        for i, obj in enumerate(objects):
            veh_tid, inf_tid = str(labels.veh_track_id[i]), str(labels.inf_track_id[i])
            obj.update({
                "from_side": str(labels.from_side[i]),
                "veh_pointcloud_timestamp": veh_ts,
                "inf_pointcloud_timestamp": inf_ts,
                "veh_frame_id": vehicle.frame_id,
                "inf_frame_id": inf_id if inf_id is not None else "-1",
                "veh_track_id": veh_tid,
                "inf_track_id": inf_tid,
                "veh_token": str(veh_tokens.get(veh_tid, "-1")) if veh_tid != "-1" else "-1",
                "inf_token": str(inf_tokens.get(inf_tid, "-1")) if inf_tid != "-1" else "-1",
            })
        write_json(self.root / COOPERATIVE_DIR / "label" / f"{vehicle.frame_id}.json", objects)

    # ----------------------------------------------------------------------------------------------
    def finish(self, split: DatasetSplit) -> None:
        """Write the three data_info.json files and the split file.

        Args:
            split: sequence ids per split; every id must have been added (sequences in no split
                are written to data_info but appear in no split list).

        Raises:
            ValueError: a split names a sequence that was not added, or finish was already called.
        """
        if self._finished:
            raise ValueError("SPDWriter.finish called twice")
        names = ("train", "val", "test")
        for name in names:
            unknown = [s for s in split.sequences(name) if s not in self._sequence_frames]
            if unknown:
                raise ValueError(f"split {name!r} names sequences {unknown} that were not added")
        for role, rows in self._rows.items():
            write_json(self.root / SIDE_DIRS[role] / DATA_INFO, rows)
        write_json(self.root / COOPERATIVE_DIR / DATA_INFO, self._coop_rows)

        def frames_of(name: str, key: str) -> list[str]:
            return [f for s in split.sequences(name) for f in self._sequence_frames[s][key]]

        write_json(self.root / SPLIT_FILE, {
            "batch_split": {n: split.sequences(n) for n in names},
            "vehicle_split": {n: frames_of(n, "vehicle") for n in names},
            "infrastructure_split": {n: frames_of(n, "infrastructure") for n in names},
            "cooperative_split": {n: frames_of(n, "cooperative") for n in names},
        })
        self._finished = True

