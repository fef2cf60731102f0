"""The nuScenes-style tables of a V2X-Sim 2.0 root, read and cross-checked (no point cloud is read).

A V2X-Sim 2.0 root (ai4ce/V2X-Sim; RESEARCH section 4.1) holds ``sweeps/LIDAR_TOP_id_k/`` (agent
``k``'s LiDAR sweeps, id_0 the roadside unit), ``maps/``, and one table folder ``<version>/``
(``v2.0-mini``, ``v2.0``, ``v1.0-mini``, ...) with the nuScenes tables. This module reads the nine
that a LiDAR reader needs:

==================  ====================================================================
table               used for
==================  ====================================================================
scene               sequences (``name`` "scene_<N>" gives the split)
sample              key frames of a scene (one sample = one time step, all agents)
sample_data         per agent (channel ``LIDAR_TOP_id_k``) and sample: the sweep file, its
                    timestamp, ``ego_pose_token`` and ``calibrated_sensor_token``
sensor              channel name of a calibrated sensor
calibrated_sensor   ``T_ego_from_lidar`` of an agent's LiDAR
ego_pose            ``T_world_from_ego`` of an agent at a sweep
sample_annotation   world-frame boxes of a sample (shared by all agents)
instance, category  an annotation's object identity and category name
==================  ====================================================================

They are read with plain ``json`` through :func:`letvic.data.spd_calib.read_json`, not with
nuscenes-devkit's ``NuScenes`` class: the devkit insists on the full nuScenes layout (it also
opens ``attribute``, ``visibility``, ``log`` and ``map`` and, where present, ``lidarseg``, fails
with an ``AssertionError`` / ``KeyError`` from inside itself on a missing table or a dangling token,
and indexes every camera record eagerly). Here a missing table, malformed JSON, a record without a
required key or a token that points nowhere is a :class:`~letvic.errors.DataFormatError` naming
the table file and the field (``[12].calibrated_sensor_token``). The committed fixture writes all
thirteen tables, and a test opens it with the devkit too.

Only key-frame (``is_key_frame``) records of the requested LiDAR channels are indexed; camera,
depth, semantic-LiDAR and 20 Hz non-key sweeps are skipped. Annotations are indexed by sample and
parsed on demand (:meth:`V2XSimTables.annotation`).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from letvic.data.quaternion import transform_from_pose, yaw_from_quaternion
from letvic.data.spd_calib import read_json
from letvic.errors import DataFormatError

#: The tables the reader needs, in the order they are checked.
REQUIRED_TABLES: tuple[str, ...] = ("scene", "sample", "sample_data", "sensor", "calibrated_sensor", "ego_pose",
                                    "sample_annotation", "instance", "category")
#: The rest of the nuScenes layout (written by the fixture so that nuscenes-devkit opens it; not read).
DEVKIT_ONLY_TABLES: tuple[str, ...] = ("attribute", "visibility", "log", "map")
#: Folder of the sweep files, one sub-folder per LiDAR channel.
SWEEPS_DIR = "sweeps"

_REQUIRED_KEYS: dict[str, tuple[str, ...]] = {
    "scene": ("token", "name"),
    "sample": ("token", "timestamp", "scene_token"),
    "sample_data": ("token", "sample_token", "ego_pose_token", "calibrated_sensor_token", "timestamp", "filename",
                    "is_key_frame"),
    "sensor": ("token", "channel"),
    "calibrated_sensor": ("token", "sensor_token", "translation", "rotation"),
    "ego_pose": ("token", "translation", "rotation"),
    "sample_annotation": ("token", "sample_token", "instance_token", "translation", "size", "rotation"),
    "instance": ("token", "category_token"),
    "category": ("token", "name"),
}
_SCENE_NAME = re.compile(r"^scene_(\d+)$")


def lidar_channel(agent_id: int) -> str:
    """The sample_data channel of agent ``agent_id``'s LiDAR (``LIDAR_TOP_id_1``)."""
    return f"LIDAR_TOP_id_{int(agent_id)}"


def scene_number(name: str) -> int | None:
    """N of a scene named ``scene_<N>`` (None for any other name)."""
    m = _SCENE_NAME.match(str(name))
    return int(m.group(1)) if m else None


def table_folders(root: Path) -> list[Path]:
    """Sub-folders of ``root`` that hold a ``sample_data.json`` or ``scene.json`` (candidate versions)."""
    if not root.is_dir():
        return []
    return sorted(d for d in root.iterdir()
                  if d.is_dir() and ((d / "sample_data.json").is_file() or (d / "scene.json").is_file()))


def find_table_folder(root: Path, version: str | None = None) -> Path:
    """The table folder ``root/<version>`` (the only candidate when ``version`` is None).

    Raises:
        DataFormatError: no candidate, several, or the named one does not exist / lacks tables.
    """
    if version is not None:
        folder = root / version
        if not folder.is_dir():
            raise DataFormatError(folder, f"V2X-Sim table folder {version!r} does not exist")
    else:
        found = table_folders(root)
        if not found:
            raise DataFormatError(root, "no V2X-Sim table folder: expected ROOT/<version>/ (e.g. v2.0-mini) holding "
                                        + ", ".join(f"{t}.json" for t in REQUIRED_TABLES))
        if len(found) > 1:
            raise DataFormatError(root, f"several table folders {[d.name for d in found]}; choose one (version=...)")
        folder = found[0]
    missing = [f"{t}.json" for t in REQUIRED_TABLES if not (folder / f"{t}.json").is_file()]
    if missing:
        raise DataFormatError(folder, f"missing V2X-Sim table(s) {', '.join(missing)} (a V2X-Sim 2.0 table folder "
                                      f"holds {', '.join(t + '.json' for t in REQUIRED_TABLES)})")
    return folder


@dataclass(frozen=True)
class SceneRecord:
    """One scene: a sequence of key frames.

    Attributes:
        token, name: from scene.json. number: N of "scene_<N>" (None otherwise).
        samples: its sample tokens in time order (sample timestamp, then table order).
    """

    token: str
    name: str
    number: int | None
    samples: tuple[str, ...]


@dataclass(frozen=True)
class SweepRecord:
    """One key-frame LiDAR sweep of one agent.

    Attributes:
        token: the sample_data token. sample_token: its sample. channel: ``LIDAR_TOP_id_k``.
        timestamp_raw: the table's timestamp (microseconds, or V2X-Sim's key-frame counter).
        path: the sweep file (``root / filename``).
        T_world_from_ego: (4, 4) the agent's ego pose at this sweep (ego_pose).
        T_ego_from_lidar: (4, 4) the LiDAR mount (calibrated_sensor).
    """

    token: str
    sample_token: str
    channel: str
    timestamp_raw: float
    path: Path
    T_world_from_ego: np.ndarray
    T_ego_from_lidar: np.ndarray

    @property
    def T_world_from_lidar(self) -> np.ndarray:
        """(4, 4) ``T_world_from_ego @ T_ego_from_lidar``."""
        return self.T_world_from_ego @ self.T_ego_from_lidar


@dataclass(frozen=True)
class Annotation:
    """One sample_annotation, parsed.

    Attributes:
        token, instance_token: from the table. category: the instance's category name.
        center: (3,) world-frame box centre (metres). size: (3,) (l, w, h) metres (the table's
            ``size`` is [w, l, h]). yaw: heading about the world z axis (radians).
    """

    token: str
    instance_token: str
    category: str
    center: np.ndarray
    size: np.ndarray
    yaw: float


def _rows(path: Path) -> list[dict]:
    rows = read_json(path)
    if not isinstance(rows, list):
        raise DataFormatError(path, f"expected a JSON list of records, got {type(rows).__name__}")
    return rows


def _check(row: Any, table: str, path: Path, i: int) -> dict:
    if not isinstance(row, dict):
        raise DataFormatError(path, "expected a JSON object", field=f"[{i}]")
    for key in _REQUIRED_KEYS[table]:
        if key not in row:
            raise DataFormatError(path, "missing key", field=f"[{i}].{key}")
    return row


def _number(value: Any, path: Path, fld: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise DataFormatError(path, f"expected a number, got {value!r}", field=fld) from None
    if not np.isfinite(out):
        raise DataFormatError(path, f"expected a finite number, got {value!r}", field=fld)
    return out


def _vector(value: Any, n: int, path: Path, fld: str) -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise DataFormatError(path, f"expected a list of {n} numbers, got {value!r}", field=fld)
    return np.array([_number(v, path, f"{fld}[{j}]") for j, v in enumerate(value)])


def _pose(row: dict, path: Path, i: int) -> np.ndarray:
    translation = _vector(row["translation"], 3, path, f"[{i}].translation")
    rotation = _vector(row["rotation"], 4, path, f"[{i}].rotation")
    try:
        return transform_from_pose(rotation, translation)
    except ValueError as exc:
        raise DataFormatError(path, str(exc), field=f"[{i}].rotation") from None


@dataclass
class V2XSimTables:
    """The indexed tables of one V2X-Sim root (build with :meth:`load`).

    Attributes:
        root: the dataset root. folder: its table folder (``root/<version>``).
        scenes: in scene.json order. sample_timestamp: raw timestamp per sample token.
        sweeps: key-frame sweeps of the requested channels by (sample token, channel).
        annotations: per sample token, indices into the sample_annotation rows.
    """

    root: Path
    folder: Path
    scenes: list[SceneRecord]
    sample_timestamp: dict[str, float]
    sweeps: dict[tuple[str, str], SweepRecord]
    annotations: dict[str, list[int]] = field(default_factory=dict)
    _annotation_rows: list[dict] = field(default_factory=list, repr=False)
    _category_of_instance: dict[str, str] = field(default_factory=dict, repr=False)

    @property
    def version(self) -> str:
        return self.folder.name

    def table_path(self, table: str) -> Path:
        return self.folder / f"{table}.json"

    @classmethod
    def load(cls, root: str | Path, channels: Iterable[str], version: str | None = None) -> V2XSimTables:
        """Read and cross-check the tables; index the key-frame sweeps of ``channels``.

        Raises:
            DataFormatError: a missing table, malformed JSON, a record without a required key, a
                token that points nowhere, a bad pose (file and field named).
        """
        root = Path(root)
        folder = find_table_folder(root, version)
        wanted = set(channels)
        path = {t: folder / f"{t}.json" for t in REQUIRED_TABLES}
        rows = {t: _rows(path[t]) for t in REQUIRED_TABLES}
        for t in REQUIRED_TABLES:
            for i, row in enumerate(rows[t]):
                _check(row, t, path[t], i)

        categories = {str(r["token"]): str(r["name"]) for r in rows["category"]}
        category_of_instance: dict[str, str] = {}
        for i, r in enumerate(rows["instance"]):
            if str(r["category_token"]) not in categories:
                raise DataFormatError(path["instance"], f"category token {r['category_token']!r} is not in category.json",
                                      field=f"[{i}].category_token")
            category_of_instance[str(r["token"])] = categories[str(r["category_token"])]

        scene_tokens = {str(r["token"]) for r in rows["scene"]}
        by_scene: dict[str, list[tuple[float, int, str]]] = {t: [] for t in scene_tokens}
        sample_timestamp: dict[str, float] = {}
        for i, r in enumerate(rows["sample"]):
            if str(r["scene_token"]) not in scene_tokens:
                raise DataFormatError(path["sample"], f"scene token {r['scene_token']!r} is not in scene.json",
                                      field=f"[{i}].scene_token")
            ts = _number(r["timestamp"], path["sample"], f"[{i}].timestamp")
            sample_timestamp[str(r["token"])] = ts
            by_scene[str(r["scene_token"])].append((ts, i, str(r["token"])))
        scenes = [SceneRecord(str(r["token"]), str(r["name"]), scene_number(str(r["name"])),
                              tuple(tok for _, _, tok in sorted(by_scene[str(r["token"])])))
                  for r in rows["scene"]]

        channel_of_sensor = {str(r["token"]): str(r["channel"]) for r in rows["sensor"]}
        calib: dict[str, tuple[int, dict]] = {}
        for i, r in enumerate(rows["calibrated_sensor"]):
            if str(r["sensor_token"]) not in channel_of_sensor:
                raise DataFormatError(path["calibrated_sensor"], f"sensor token {r['sensor_token']!r} is not in "
                                      "sensor.json", field=f"[{i}].sensor_token")
            calib[str(r["token"])] = (i, r)
        poses = {str(r["token"]): (i, r) for i, r in enumerate(rows["ego_pose"])}

        sweeps: dict[tuple[str, str], SweepRecord] = {}
        calib_cache: dict[str, np.ndarray] = {}
        sd_path = path["sample_data"]
        for i, r in enumerate(rows["sample_data"]):
            cs = calib.get(str(r["calibrated_sensor_token"]))
            if cs is None:
                raise DataFormatError(sd_path, f"calibrated sensor {r['calibrated_sensor_token']!r} is not in "
                                      "calibrated_sensor.json", field=f"[{i}].calibrated_sensor_token")
            channel = channel_of_sensor[str(cs[1]["sensor_token"])]
            if channel not in wanted or not bool(r["is_key_frame"]):
                continue
            sample = str(r["sample_token"])
            if sample not in sample_timestamp:
                raise DataFormatError(sd_path, f"sample token {sample!r} is not in sample.json",
                                      field=f"[{i}].sample_token")
            pose = poses.get(str(r["ego_pose_token"]))
            if pose is None:
                raise DataFormatError(sd_path, f"ego pose {r['ego_pose_token']!r} is not in ego_pose.json",
                                      field=f"[{i}].ego_pose_token")
            if (sample, channel) in sweeps:
                raise DataFormatError(sd_path, f"a second key-frame {channel} record for sample {sample}",
                                      field=f"[{i}].sample_token")
            cs_token = str(r["calibrated_sensor_token"])
            if cs_token not in calib_cache:
                calib_cache[cs_token] = _pose(cs[1], path["calibrated_sensor"], cs[0])
            sweeps[(sample, channel)] = SweepRecord(
                token=str(r["token"]), sample_token=sample, channel=channel,
                timestamp_raw=_number(r["timestamp"], sd_path, f"[{i}].timestamp"),
                path=root / str(r["filename"]), T_world_from_ego=_pose(pose[1], path["ego_pose"], pose[0]),
                T_ego_from_lidar=calib_cache[cs_token])

        annotations: dict[str, list[int]] = {}
        ann_path = path["sample_annotation"]
        for i, r in enumerate(rows["sample_annotation"]):
            if str(r["sample_token"]) not in sample_timestamp:
                raise DataFormatError(ann_path, f"sample token {r['sample_token']!r} is not in sample.json",
                                      field=f"[{i}].sample_token")
            if str(r["instance_token"]) not in category_of_instance:
                raise DataFormatError(ann_path, f"instance token {r['instance_token']!r} is not in instance.json",
                                      field=f"[{i}].instance_token")
            annotations.setdefault(str(r["sample_token"]), []).append(i)
        return cls(root, folder, scenes, sample_timestamp, sweeps, annotations, rows["sample_annotation"],
                   category_of_instance)

    def annotation(self, index: int) -> Annotation:
        """Row ``index`` of sample_annotation, parsed (size [w, l, h] -> (l, w, h)).

        Raises:
            DataFormatError: a translation / size / rotation that is not 3 / 3 / 4 finite numbers, or
                a rotation that is not a unit quaternion.
        """
        path = self.table_path("sample_annotation")
        r = self._annotation_rows[index]
        center = _vector(r["translation"], 3, path, f"[{index}].translation")
        w, l, h = _vector(r["size"], 3, path, f"[{index}].size")
        rotation = _vector(r["rotation"], 4, path, f"[{index}].rotation")
        try:
            yaw = yaw_from_quaternion(rotation)
        except ValueError as exc:
            raise DataFormatError(path, str(exc), field=f"[{index}].rotation") from None
        instance = str(r["instance_token"])
        return Annotation(str(r["token"]), instance, self._category_of_instance[instance], center,
                          np.array([l, w, h]), yaw)

    def sample_annotations(self, sample_token: str) -> list[Annotation]:
        """Every annotation of a sample, parsed, in table order."""
        return [self.annotation(i) for i in self.annotations.get(sample_token, [])]
