"""Predictions and the nuScenes results files (tracking submission format and its detection twin).

A model's output per frame is a :class:`FramePredictions` (boxes in the vehicle LiDAR frame plus the
frame's LiDAR pose). A results file is what the devkit reads::

    {"meta": {"use_camera": false, "use_lidar": true, ...},
     "results": {sample_token: [entry, ...], ...}}

with, per entry, ``sample_token``, ``translation`` [x, y, z] (world frame, metres, box centre),
``size`` [w, l, h] (metres), ``rotation`` quaternion [w, x, y, z] (the yaw about world +z),
``velocity`` [vx, vy] (world frame, m/s) and either ``tracking_id``, ``tracking_name``,
``tracking_score`` (tracking) or ``detection_name``, ``detection_score``, ``attribute_name`` ("")
(detection). The sample token is the vehicle frame id. World coordinates: vehicle LiDAR -> NovAtel ->
world, i.e. ``T_world_from_lidar = T_world_from_novatel @ T_novatel_from_lidar``. Values are written
at the fixed precision of :mod:`letvic.data.precision`: metres and m/s to 1e-6, quaternion components
to 1e-10, scores to 1e-9.

:func:`read_results` validates every entry and raises :class:`~letvic.errors.DataFormatError`
naming the file, the entry (``results['000009'][3]``) and the field; a score outside [0, 1] is
refused (the devkit's thresholds assume it). A rotation quaternion whose norm is off 1 by more
than ``QUATERNION_NORM_TOLERANCE`` is normalised (its yaw would otherwise change with its scale),
counted in :attr:`Results.normalised_quaternions` and warned about once per file on the
``letvic.eval`` logger. A file that is not UTF-8, or JSON nested too deeply to parse, is a
``DataFormatError`` too.
"""

from __future__ import annotations

import enum
import json
import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from letvic.data.objects import Detections, TrackedObjects
from letvic.data.precision import LENGTH_DECIMALS, UNIT_DECIMALS, VALUE_DECIMALS, fixed_array
from letvic.errors import DataFormatError
from letvic.eval.protocol import SPD_NUSCENES_V1, EvalProtocol
from letvic.geometry.boxes import Boxes3D

logger = logging.getLogger("letvic.eval")

#: quaternions whose norm differs from 1 by more than this are normalised (and counted) on reading
QUATERNION_NORM_TOLERANCE: float = 1e-6


class ResultKind(enum.Enum):
    """Which submission format a results file follows."""

    DETECTION = "detection"
    TRACKING = "tracking"

    @property
    def name_field(self) -> str:
        return f"{self.value}_name"

    @property
    def score_field(self) -> str:
        return f"{self.value}_score"

    @property
    def required_fields(self) -> tuple[str, ...]:
        common = ("sample_token", "translation", "size", "rotation", "velocity")
        if self is ResultKind.TRACKING:
            return common + ("tracking_id", "tracking_name", "tracking_score")
        return common + ("detection_name", "detection_score", "attribute_name")

    @classmethod
    def parse(cls, value: str | ResultKind) -> ResultKind:
        if isinstance(value, ResultKind):
            return value
        try:
            return cls(value)
        except ValueError:
            raise ValueError(f"unknown results kind {value!r}; expected 'detection' or 'tracking'") from None


def _object_array(values, n: int, what: str, default: str = "") -> np.ndarray:
    if values is None:
        return np.full(n, default, dtype=object)
    arr = np.asarray([str(v) for v in values], dtype=object).reshape(-1)
    if arr.shape[0] != n:
        raise ValueError(f"{what}: expected {n} entries, got {arr.shape[0]}")
    return arr


def _float_array(values, n: int, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if arr.shape[0] != n:
        raise ValueError(f"{what}: expected {n} entries, got {arr.shape[0]}")
    return arr


@dataclass(frozen=True)
class SampleBoxes:
    """The scored boxes of one sample (one vehicle frame), all arrays of length N.

    Attributes:
        sample_token: the vehicle frame id ("000009").
        boxes: the N boxes; in a :class:`Results` they are in the "world" frame.
        class_name: (N,) object array of class names ("car", ...).
        score: (N,) float64 confidence (tracking: the per-box score, before track averaging).
        track_id: (N,) object array of track-id strings ("" for detections).
    """

    sample_token: str
    boxes: Boxes3D
    class_name: np.ndarray
    score: np.ndarray
    track_id: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.boxes)
        object.__setattr__(self, "class_name", _object_array(self.class_name, n, "class_name"))
        object.__setattr__(self, "score", _float_array(self.score, n, "score"))
        object.__setattr__(self, "track_id", _object_array(self.track_id, n, "track_id"))

    @classmethod
    def empty(cls, sample_token: str, frame: str = "world") -> SampleBoxes:
        return cls(sample_token, Boxes3D.empty(frame), [], np.zeros(0))

    def __len__(self) -> int:
        return len(self.boxes)

    def select(self, index: np.ndarray) -> SampleBoxes:
        """Subset by boolean mask or integer indices."""
        return SampleBoxes(
            self.sample_token, self.boxes.select(index), self.class_name[index], self.score[index],
            self.track_id[index],
        )


@dataclass
class FramePredictions:
    """What a detector or tracker outputs for one vehicle frame.

    Attributes:
        frame_id: the vehicle frame id (the sample token in results files).
        boxes: the N predicted boxes, normally in "vehicle_lidar" (boxes already in "world" are
            written as they are).
        class_name: (N,) object array of class names of the protocol.
        score: (N,) float64 confidence in [0, 1].
        track_id: (N,) object array of track ids ("" for a pure detector); unique per object within
            a sequence.
        T_world_from_lidar: (4, 4) vehicle LiDAR pose in the world at this frame (vehicle LiDAR ->
            NovAtel -> world), ``AgentFrame.T_world_from_lidar``.
    """

    frame_id: str
    boxes: Boxes3D
    class_name: np.ndarray
    score: np.ndarray
    T_world_from_lidar: np.ndarray
    track_id: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.boxes)
        self.class_name = _object_array(self.class_name, n, "class_name")
        self.score = _float_array(self.score, n, "score")
        self.track_id = _object_array(self.track_id, n, "track_id")
        self.T_world_from_lidar = np.asarray(self.T_world_from_lidar, dtype=np.float64)
        if self.T_world_from_lidar.shape != (4, 4):
            raise ValueError(f"frame {self.frame_id}: T_world_from_lidar must be (4, 4)")

    @classmethod
    def from_tracked(cls, frame_id: str, tracked: TrackedObjects, T_world_from_lidar: np.ndarray) -> FramePredictions:
        """A tracker's output of one frame (LET-VIC's ``StepOutput.tracked_objects``, AB3DMOT);
        integer track ids become strings."""
        return cls(frame_id, tracked.boxes, tracked.class_names, tracked.scores, T_world_from_lidar,
                   track_id=[str(int(t)) for t in tracked.track_ids])

    @classmethod
    def from_detections(cls, frame_id: str, detections: Detections, T_world_from_lidar: np.ndarray) -> FramePredictions:
        """A detector's output of one frame (no track ids: detection results only)."""
        return cls(frame_id, detections.boxes, detections.class_names, detections.scores, T_world_from_lidar)

    def to_world(self) -> SampleBoxes:
        """The predictions as world-frame :class:`SampleBoxes`."""
        if self.boxes.frame == "world":
            boxes = self.boxes
        elif self.boxes.frame == "vehicle_lidar":
            boxes = self.boxes.transform(self.T_world_from_lidar, "world")
        else:
            raise ValueError(
                f"frame {self.frame_id}: predicted boxes must be in 'vehicle_lidar' or 'world', "
                f"got {self.boxes.frame!r}"
            )
        return SampleBoxes(self.frame_id, boxes, self.class_name, self.score, self.track_id)


@dataclass(frozen=True)
class ResultsMeta:
    """The ``meta`` block of a submission: which modalities the method used."""

    use_camera: bool = False
    use_lidar: bool = True
    use_radar: bool = False
    use_map: bool = False
    use_external: bool = False


@dataclass
class Results:
    """A whole results file: scored world-frame boxes per sample token.

    Attributes:
        kind: detection or tracking format.
        samples: sample token -> its boxes (frame "world"), in file order.
        meta: the modality flags.
        normalised_quaternions: boxes of a read file whose rotation was not a unit quaternion (normalised).
    """

    kind: ResultKind
    samples: dict[str, SampleBoxes] = field(default_factory=dict)
    meta: ResultsMeta = field(default_factory=ResultsMeta)
    normalised_quaternions: int = 0

    @property
    def num_boxes(self) -> int:
        return sum(len(s) for s in self.samples.values())

    def as_detection(self) -> Results:
        """The same boxes as detections, scored with their per-box (tracking) score."""
        samples = {
            t: SampleBoxes(t, s.boxes, s.class_name, s.score, None) for t, s in self.samples.items()
        }
        return Results(ResultKind.DETECTION, samples, self.meta)


def results_from_predictions(
    predictions: Iterable[FramePredictions], kind: ResultKind | str, protocol: EvalProtocol = SPD_NUSCENES_V1
) -> Results:
    """Collect per-frame predictions (vehicle LiDAR) into world-frame :class:`Results`.

    The tracking format holds the protocol's tracking classes only: boxes of other classes (traffic
    cones) are left out of tracking results; write detection results to score them.

    Raises:
        ValueError: two predictions for the same frame, a class outside the protocol, or a
            tracking box without a track id.
    """
    kind = ResultKind.parse(kind)
    known = set(protocol.detection_classes)
    keep_classes = set(protocol.classes(kind.value))
    samples: dict[str, SampleBoxes] = {}
    for pred in predictions:
        if pred.frame_id in samples:
            raise ValueError(f"two predictions for frame {pred.frame_id}")
        unknown = sorted({str(c) for c in pred.class_name} - known)
        if unknown:
            raise ValueError(f"frame {pred.frame_id}: classes {unknown} are not {protocol.name} classes "
                             f"{list(protocol.detection_classes)}")
        sample = pred.to_world()
        sample = sample.select(np.array([c in keep_classes for c in sample.class_name], dtype=bool))
        if kind is ResultKind.TRACKING and any(t == "" for t in sample.track_id):
            raise ValueError(f"frame {pred.frame_id}: tracking results need a track id for every box")
        samples[pred.frame_id] = sample
    return Results(kind, samples)


def yaw_to_quaternion(yaw: np.ndarray) -> np.ndarray:
    """(N,) yaw about +z (radians) -> (N, 4) unit quaternions [w, x, y, z]."""
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    q = np.zeros((yaw.shape[0], 4))
    q[:, 0] = np.cos(yaw / 2)
    q[:, 3] = np.sin(yaw / 2)
    return q


def quaternion_to_yaw(q: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions [w, x, y, z] -> (N,) yaw: the heading of the rotated x axis in the xy plane
    (the devkit's ``quaternion_yaw``)."""
    q = np.asarray(q, dtype=np.float64).reshape(-1, 4)
    w, x, y, z = q.T
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r10 = 2.0 * (x * y + w * z)
    return np.arctan2(r10, r00)


def _entries(sample: SampleBoxes, kind: ResultKind) -> list[dict]:
    b = sample.boxes
    center = fixed_array(b.center, LENGTH_DECIMALS).tolist()
    wlh = b.size[:, [1, 0, 2]]  # (l, w, h) -> [w, l, h]
    # a positive size under half a micrometre stays positive (the reader requires sizes > 0)
    size = np.where(wlh > 0, np.maximum(fixed_array(wlh, LENGTH_DECIMALS), 10.0 ** -LENGTH_DECIMALS), wlh).tolist()
    rotation = fixed_array(yaw_to_quaternion(b.yaw), UNIT_DECIMALS).tolist()
    velocity = fixed_array(b.velocity, LENGTH_DECIMALS).tolist()
    score = fixed_array(sample.score, VALUE_DECIMALS).tolist()
    out = []
    for i in range(len(b)):
        entry = {
            "sample_token": sample.sample_token,
            "translation": center[i],
            "size": size[i],
            "rotation": rotation[i],
            "velocity": velocity[i],
        }
        if kind is ResultKind.TRACKING:
            entry["tracking_id"] = str(sample.track_id[i])
            entry["tracking_name"] = str(sample.class_name[i])
            entry["tracking_score"] = score[i]
        else:
            entry["detection_name"] = str(sample.class_name[i])
            entry["detection_score"] = score[i]
            entry["attribute_name"] = ""
        out.append(entry)
    return out


def results_to_json(results: Results) -> dict:
    """The submission as a JSON-ready dict (boxes must be in the "world" frame)."""
    payload = {}
    for token, sample in results.samples.items():
        if sample.boxes.frame != "world":
            raise ValueError(f"sample {token}: results boxes must be in 'world', got {sample.boxes.frame!r}")
        payload[token] = _entries(sample, results.kind)
    meta = {f.name: bool(getattr(results.meta, f.name)) for f in fields(ResultsMeta)}
    return {"meta": meta, "results": payload}


def write_results(path: str | Path, results: Results) -> Path:
    """Write a submission file; NaN or infinite values are refused (``ValueError``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = results_to_json(results)
    text = json.dumps(payload, allow_nan=False)
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------
# Reading and validation
# ---------------------------------------------------------------------------------------------

def _finite_list(path, where: str, entry: dict, name: str, length: int) -> list[float]:
    value = entry[name]
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise DataFormatError(path, f"{where}: expected a list of {length} numbers, got {value!r}", field=name)
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise DataFormatError(path, f"{where}: expected numbers, got {value!r}", field=name)
        if not math.isfinite(v):
            raise DataFormatError(path, f"{where}: value {v!r} is not finite", field=name)
        out.append(float(v))
    return out


def _finite_number(path, where: str, entry: dict, name: str) -> float:
    v = entry[name]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise DataFormatError(path, f"{where}: expected a number, got {v!r}", field=name)
    if not math.isfinite(v):
        raise DataFormatError(path, f"{where}: value {v!r} is not finite", field=name)
    return float(v)


def detect_kind(payload: Mapping) -> ResultKind | None:
    """The format of a parsed results payload from its first entry (None when it has no entries)."""
    results = payload.get("results") if isinstance(payload, Mapping) else None
    if not isinstance(results, Mapping):
        return None
    for entries in results.values():
        if isinstance(entries, list):
            for entry in entries:
                if isinstance(entry, Mapping):
                    if "tracking_name" in entry:
                        return ResultKind.TRACKING
                    if "detection_name" in entry:
                        return ResultKind.DETECTION
    return None


def parse_results(
    payload: Mapping,
    path: str | Path = "<results>",
    kind: ResultKind | str | None = None,
    known_tokens: Iterable[str] | None = None,
    protocol: EvalProtocol = SPD_NUSCENES_V1,
) -> Results:
    """Validate a parsed submission and build :class:`Results` (boxes in "world").

    Args:
        payload: the parsed JSON.
        path: the file name used in error messages.
        kind: the expected format; None infers it from the entries (an empty file is "tracking"
            unless told otherwise).
        known_tokens: the sample tokens of the evaluated split; an entry outside it is an error.
        protocol: gives the allowed class names and the per-sample box limit.

    Raises:
        DataFormatError: naming the entry (``results['000009'][3]``) and the field, for a missing
            field, a wrong class name, a NaN / non-number, a non-positive size, a zero quaternion,
            an unknown or mismatched sample token, a tracking id repeated within a sample, or too
            many boxes in a sample.
    """
    if not isinstance(payload, Mapping):
        raise DataFormatError(path, "expected a JSON object with 'meta' and 'results'")
    if "results" not in payload:
        raise DataFormatError(path, "missing the top-level 'results' object", field="results")
    raw = payload["results"]
    if not isinstance(raw, Mapping):
        raise DataFormatError(path, "'results' must map sample tokens to lists of boxes", field="results")
    detected = detect_kind(payload)
    if kind is None:
        kind = detected or ResultKind.TRACKING
    kind = ResultKind.parse(kind)
    if detected is not None and detected is not kind:
        raise DataFormatError(
            path, f"expected a {kind.value} results file, but its entries have '{detected.name_field}'",
            field=kind.name_field,
        )
    allowed = protocol.classes(kind.value)
    known = None if known_tokens is None else set(known_tokens)

    meta_raw = payload.get("meta", {})
    if not isinstance(meta_raw, Mapping):
        raise DataFormatError(path, "'meta' must be an object", field="meta")
    meta = ResultsMeta(**{f.name: bool(meta_raw.get(f.name, getattr(ResultsMeta(), f.name))) for f in fields(ResultsMeta)})

    samples: dict[str, SampleBoxes] = {}
    normalised = 0
    for token, entries in raw.items():
        if known is not None and token not in known:
            raise DataFormatError(
                path, f"results[{token!r}]: unknown sample token (not a vehicle frame of the evaluated split)",
                field="sample_token",
            )
        if not isinstance(entries, list):
            raise DataFormatError(path, f"results[{token!r}]: expected a list of boxes", field="results")
        if len(entries) > protocol.max_boxes_per_sample:
            raise DataFormatError(
                path, f"results[{token!r}]: {len(entries)} boxes, at most {protocol.max_boxes_per_sample} "
                f"per sample are allowed ({protocol.name})",
            )
        n = len(entries)
        center = np.zeros((n, 3))
        size = np.zeros((n, 3))
        quat = np.zeros((n, 4))
        vel = np.zeros((n, 2))
        names, scores, ids = [], np.zeros(n), []
        seen_ids: dict[str, str] = {}
        for i, entry in enumerate(entries):
            where = f"results[{token!r}][{i}]"
            if not isinstance(entry, Mapping):
                raise DataFormatError(path, f"{where}: expected an object, got {type(entry).__name__}")
            for name in kind.required_fields:
                if name not in entry:
                    raise DataFormatError(path, f"{where}: missing field", field=name)
            if entry["sample_token"] != token:
                raise DataFormatError(
                    path, f"{where}: sample_token {entry['sample_token']!r} differs from its key {token!r}",
                    field="sample_token",
                )
            center[i] = _finite_list(path, where, entry, "translation", 3)
            w, l, h = _finite_list(path, where, entry, "size", 3)
            if min(w, l, h) <= 0:
                raise DataFormatError(path, f"{where}: sizes must be > 0, got {[w, l, h]}", field="size")
            size[i] = (l, w, h)
            q = _finite_list(path, where, entry, "rotation", 4)
            norm = math.sqrt(sum(v * v for v in q))
            if norm < 1e-6:
                raise DataFormatError(path, f"{where}: rotation is a zero quaternion", field="rotation")
            if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
                q = [v / norm for v in q]
                normalised += 1
            quat[i] = q
            vel[i] = _finite_list(path, where, entry, "velocity", 2)
            cls_name = entry[kind.name_field]
            if cls_name not in allowed:
                raise DataFormatError(
                    path, f"{where}: unknown class {cls_name!r}; {protocol.name} {kind.value} classes are "
                    f"{list(allowed)}", field=kind.name_field,
                )
            names.append(cls_name)
            scores[i] = _finite_number(path, where, entry, kind.score_field)
            if not 0.0 <= scores[i] <= 1.0:
                raise DataFormatError(path, f"{where}: score {scores[i]!r} is outside [0, 1]", field=kind.score_field)
            if kind is ResultKind.TRACKING:
                tid = entry["tracking_id"]
                if isinstance(tid, bool) or not isinstance(tid, (str, int)) or str(tid) == "":
                    raise DataFormatError(path, f"{where}: expected a non-empty string id, got {tid!r}",
                                          field="tracking_id")
                if str(tid) in seen_ids:
                    raise DataFormatError(
                        path, f"{where}: tracking_id {tid!r} repeats {seen_ids[str(tid)]} in the same sample "
                        "(one box per track and sample)", field="tracking_id",
                    )
                seen_ids[str(tid)] = f"results[{token!r}][{i}]"
                ids.append(str(tid))
            else:
                if not isinstance(entry["attribute_name"], str):
                    raise DataFormatError(path, f"{where}: expected a string", field="attribute_name")
        boxes = Boxes3D(center, size, quaternion_to_yaw(quat), vel, "world")
        samples[token] = SampleBoxes(token, boxes, names, scores, ids if kind is ResultKind.TRACKING else None)
    if normalised:
        logger.warning("%s: %d rotation(s) were not unit quaternions and were normalised (field 'rotation')",
                       path, normalised)
    return Results(kind, samples, meta, normalised)


def read_results(
    path: str | Path,
    kind: ResultKind | str | None = None,
    known_tokens: Iterable[str] | None = None,
    protocol: EvalProtocol = SPD_NUSCENES_V1,
) -> Results:
    """Read and validate a results file (see :func:`parse_results` for the checks)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DataFormatError(path, f"cannot read the results file ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise DataFormatError(path, f"not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        payload = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataFormatError(path, f"not valid JSON: {exc}") from None
    except RecursionError:
        raise DataFormatError(path, "JSON nested too deeply to be a results file") from None
    return parse_results(payload, path, kind, known_tokens, protocol)
