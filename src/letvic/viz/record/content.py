"""What one recorded vehicle frame holds, independent of the file format (Rerun or MCAP).

A :class:`RecordedFrame` is built from a :class:`~letvic.data.structures.CooperativeFrame` (the sweeps, the
poses, the ground truth) and the run's predictions of that frame. Everything it holds is in the frame
of the vehicle LiDAR at that time ("vehicle_lidar"), except the ego pose, which places that frame in
the "map" frame:

- map: the dataset's world frame shifted by ``map_origin``, the vehicle LiDAR position at the first
  recorded frame of the sequence (world coordinates of real data are large - hundreds of kilometres
  in UTM-like frames - and viewers draw in float32; the shift keeps centimetres). A new sequence
  gets a new origin.
- the infrastructure points are moved into "vehicle_lidar" with the dataset's own ``T_veh_from_inf``
  (the pose chain through the world plus ``system_error_offset``), as the model sees them.
- predicted boxes of a results file are in the world frame; they are moved into "vehicle_lidar" with
  the inverse of the frame's ``T_world_from_lidar``.
"""

from __future__ import annotations

import colorsys
import math
import zlib
from dataclasses import dataclass, field

import numpy as np

from letvic.data.structures import CooperativeFrame
from letvic.eval.protocol import SPD_NUSCENES_V1
from letvic.eval.results import FramePredictions, SampleBoxes
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import invert, transform_points

#: class name -> class id in the recordings (the protocol's detection classes, in order); others get
#: ``OTHER_CLASS_ID``
CLASS_IDS: dict[str, int] = {name: i for i, name in enumerate(SPD_NUSCENES_V1.detection_classes)}
OTHER_CLASS_ID: int = len(CLASS_IDS)

#: RGB colours (0-255) of the fixed layers: vehicle points, infrastructure points, ground truth
VEHICLE_RGB: tuple[int, int, int] = (31, 119, 180)
INFRASTRUCTURE_RGB: tuple[int, int, int] = (255, 127, 14)
GT_RGB: tuple[int, int, int] = (44, 160, 44)


def track_rgb(track_id: str) -> tuple[int, int, int]:
    """A stable, saturated RGB colour (0-255) for a track id: the same id has the same colour in every
    frame, run and format (a CRC of the id picks the hue)."""
    h = zlib.crc32(str(track_id).encode("utf-8"))
    hue = ((h & 0xFFFF) / 0x10000 * 0.618033988749895 * 7.0) % 1.0
    value = 0.75 + 0.25 * ((h >> 16) & 0xFF) / 255.0
    r, g, b = colorsys.hsv_to_rgb(hue, 0.85, value)
    return int(round(255 * r)), int(round(255 * g)), int(round(255 * b))


def class_id(name: str) -> int:
    """The recording's class id of a class name (``OTHER_CLASS_ID`` when it is not a protocol class)."""
    return CLASS_IDS.get(str(name), OTHER_CLASS_ID)


@dataclass(frozen=True)
class RecordedBoxes:
    """N labelled boxes of one frame in "vehicle_lidar".

    Attributes:
        boxes: the N boxes (centre x, y, z and size l, w, h in metres, yaw in radians), frame "vehicle_lidar".
        class_name: (N,) object array of class names.
        track_id: (N,) object array of track ids ("" for a detection without one).
        score: (N,) float64 confidence in [0, 1]; NaN for ground truth.
    """

    boxes: Boxes3D
    class_name: np.ndarray
    track_id: np.ndarray
    score: np.ndarray

    def __post_init__(self) -> None:
        if self.boxes.frame != "vehicle_lidar":
            raise ValueError(f"recorded boxes must be in 'vehicle_lidar', got {self.boxes.frame!r}")
        n = len(self.boxes)
        for name in ("class_name", "track_id", "score"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name}: expected {n} entries, got {len(getattr(self, name))}")

    @classmethod
    def empty(cls) -> RecordedBoxes:
        return cls(Boxes3D.empty("vehicle_lidar"), np.zeros(0, dtype=object), np.zeros(0, dtype=object), np.zeros(0))

    def __len__(self) -> int:
        return len(self.boxes)

    def labels(self) -> list[str]:
        """One display label per box: ``"<track id> <class> <score>"`` (parts that are empty left out)."""
        out = []
        for tid, name, score in zip(self.track_id, self.class_name, self.score):
            parts = [str(tid)] if str(tid) else []
            parts.append(str(name))
            if not math.isnan(float(score)):
                parts.append(f"{float(score):.2f}")
            out.append(" ".join(parts))
        return out

    def quaternions_xyzw(self) -> np.ndarray:
        """(N, 4) float64 rotations of the boxes about +z, as quaternions [x, y, z, w]."""
        yaw = self.boxes.yaw
        q = np.zeros((len(yaw), 4))
        q[:, 2] = np.sin(yaw / 2)
        q[:, 3] = np.cos(yaw / 2)
        return q

    def rgb(self, fixed: tuple[int, int, int] | None = None) -> np.ndarray:
        """(N, 3) uint8 colours: ``fixed`` for every box, or per track id (:func:`track_rgb`; boxes without
        a track id by class)."""
        if fixed is not None:
            return np.tile(np.array(fixed, dtype=np.uint8), (len(self), 1))
        keys = [str(t) if str(t) else f"class:{c}" for t, c in zip(self.track_id, self.class_name)]
        return np.array([track_rgb(k) for k in keys], dtype=np.uint8).reshape(-1, 3)


@dataclass(frozen=True)
class RecordedFrame:
    """One vehicle frame of a recording.

    Attributes:
        index: position of the frame in the recording (0, 1, ...).
        sequence_id, frame_id: the vehicle sequence and frame ids.
        timestamp: the vehicle sweep time in seconds (the recordings' time axis).
        T_map_from_lidar: (4, 4) the ego pose: vehicle LiDAR frame -> map frame (module docstring).
        map_origin: (3,) float64 world coordinates (metres) of the map frame's origin.
        vehicle_points: (N, 4) float32 x, y, z (metres), intensity of the vehicle sweep, "vehicle_lidar".
        infrastructure_points: (M, 4) float32 infrastructure sweep paired with the frame, in "vehicle_lidar"
            (kept when a vehicle-only model did not use it); (0, 4) when the frame has none (no sweep, or a
            runtime that receives features, not points).
        gt: the cooperative ground truth.
        predictions: the run's boxes of this frame (empty when none).
        trails: track id -> (K, 3) float64 centres of its last seconds in "vehicle_lidar", oldest first,
            ending at its current centre (tracks of this frame only).
        infrastructure_frame_id: the infrastructure frame used ("" when none).
        latency_s: vehicle minus infrastructure sweep time (s) of the pair the model used; None when
            vehicle-only.
        message_age_s: age (s) of the infrastructure message when it was used (a runtime measures it;
            offline it is ``latency_s``); None when vehicle-only.
        latency_frames: the requested delay k in frames.
        vehicle_only: the model ran without infrastructure input at this frame.
    """

    index: int
    sequence_id: str
    frame_id: str
    timestamp: float
    T_map_from_lidar: np.ndarray
    map_origin: np.ndarray
    vehicle_points: np.ndarray
    infrastructure_points: np.ndarray
    gt: RecordedBoxes
    predictions: RecordedBoxes
    trails: dict[str, np.ndarray] = field(default_factory=dict)
    infrastructure_frame_id: str = ""
    latency_s: float | None = None
    message_age_s: float | None = None
    latency_frames: int = 0
    vehicle_only: bool = False

    @property
    def T_world_from_lidar(self) -> np.ndarray:
        """(4, 4) the ego pose in the dataset's world frame."""
        T = np.array(self.T_map_from_lidar, dtype=np.float64)
        T[:3, 3] += self.map_origin
        return T


class TrackTrails:
    """The recent centres of each track, kept in the world frame so that ego motion does not bend them.

    Args:
        seconds: how far back a trail reaches (s); a track not seen for that long is forgotten.
    """

    def __init__(self, seconds: float = 3.0) -> None:
        if not seconds >= 0:
            raise ValueError(f"trail length must be >= 0 s, got {seconds}")
        self.seconds = float(seconds)
        self._points: dict[str, list[tuple[float, np.ndarray]]] = {}

    def reset(self) -> None:
        """Forget every track (a new sequence: its track ids are new objects)."""
        self._points.clear()

    def update(self, timestamp: float, track_ids: np.ndarray, centers_world: np.ndarray) -> None:
        """Add the centres (N, 3, world, metres) of the tracks ``track_ids`` (N,) seen at ``timestamp`` (s);
        ids "" are skipped."""
        for tid, c in zip(track_ids, np.asarray(centers_world, dtype=np.float64).reshape(-1, 3)):
            if str(tid):
                self._points.setdefault(str(tid), []).append((float(timestamp), c.copy()))
        horizon = float(timestamp) - self.seconds
        for tid in list(self._points):
            kept = [(t, c) for t, c in self._points[tid] if t >= horizon - 1e-9]
            if kept:
                self._points[tid] = kept
            else:
                del self._points[tid]

    def trails(self, track_ids: np.ndarray, T_lidar_from_world: np.ndarray) -> dict[str, np.ndarray]:
        """Track id -> (K, 3) centres in the frame of ``T_lidar_from_world`` (oldest first), for ``track_ids``."""
        out = {}
        for tid in track_ids:
            pts = self._points.get(str(tid))
            if pts:
                out[str(tid)] = transform_points(T_lidar_from_world, np.stack([c for _, c in pts]))
        return out


def _predicted_boxes(predictions: FramePredictions | SampleBoxes | None, T_lidar_from_world: np.ndarray,
                     T_world_from_lidar: np.ndarray) -> RecordedBoxes:
    if predictions is None:
        return RecordedBoxes.empty()
    boxes = predictions.boxes
    if boxes.frame == "world":
        boxes = boxes.transform(T_lidar_from_world, "vehicle_lidar")
    elif boxes.frame != "vehicle_lidar":
        raise ValueError(f"predicted boxes must be in 'vehicle_lidar' or 'world', got {boxes.frame!r}")
    return RecordedBoxes(boxes, np.asarray(predictions.class_name, dtype=object),
                         np.asarray(predictions.track_id, dtype=object),
                         np.asarray(predictions.score, dtype=np.float64))


def recorded_frame(
    index: int,
    frame: CooperativeFrame,
    predictions: FramePredictions | SampleBoxes | None,
    map_origin: np.ndarray,
    trails: TrackTrails,
    message_age_s: float | None = None,
    vehicle_only: bool | None = None,
) -> RecordedFrame:
    """Build the :class:`RecordedFrame` of one cooperative frame and updates ``trails`` with its tracks.

    Args:
        index: the frame's position in the recording.
        frame: the cooperative frame (its vehicle sweep, pose, GT and, when present, infrastructure sweep).
        predictions: the run's boxes of this frame (vehicle LiDAR or world frame), or None.
        map_origin: (3,) world coordinates of the map frame's origin (the caller picks it per sequence).
        trails: the track history of the sequence (updated here).
        message_age_s: measured age of the infrastructure message used (a runtime); default ``latency_s``.
        vehicle_only: whether the model ran without infrastructure input; default: the frame has no
            infrastructure sweep.
    """
    T_world_from_lidar = frame.vehicle.T_world_from_lidar
    T_lidar_from_world = invert(T_world_from_lidar)
    T_map_from_lidar = np.array(T_world_from_lidar, dtype=np.float64)
    T_map_from_lidar[:3, 3] -= np.asarray(map_origin, dtype=np.float64)
    infra = frame.infrastructure
    if infra is not None and frame.T_veh_from_inf is not None and len(infra.points):
        infra_points = transform_points(frame.T_veh_from_inf, infra.points).astype(np.float32)
    else:
        infra_points = np.zeros((0, 4), np.float32)
    only = infra is None if vehicle_only is None else bool(vehicle_only)
    latency = None if infra is None or only else float(frame.latency_s)
    age = None if only else (latency if message_age_s is None else float(message_age_s))
    gt = frame.gt
    gt_boxes = gt.boxes
    if gt_boxes.frame != "vehicle_lidar":
        gt_boxes = gt_boxes.transform(T_lidar_from_world, "vehicle_lidar")
    recorded_gt = RecordedBoxes(gt_boxes, np.asarray(gt.class_name, dtype=object),
                                np.asarray(gt.track_id, dtype=object), np.full(len(gt), np.nan))
    preds = _predicted_boxes(predictions, T_lidar_from_world, T_world_from_lidar)
    if len(preds):
        world_centers = transform_points(T_world_from_lidar, preds.boxes.center)
        trails.update(frame.vehicle.timestamp, preds.track_id, world_centers)
    else:
        trails.update(frame.vehicle.timestamp, np.zeros(0, dtype=object), np.zeros((0, 3)))
    return RecordedFrame(
        index=index, sequence_id=str(frame.sequence_id), frame_id=str(frame.frame_id),
        timestamp=float(frame.vehicle.timestamp), T_map_from_lidar=T_map_from_lidar,
        map_origin=np.asarray(map_origin, dtype=np.float64).copy(),
        vehicle_points=np.asarray(frame.vehicle.points, dtype=np.float32),
        infrastructure_points=infra_points, gt=recorded_gt, predictions=preds,
        trails=trails.trails([t for t in preds.track_id if str(t)], T_lidar_from_world),
        infrastructure_frame_id="" if infra is None else str(infra.frame_id),
        latency_s=latency, message_age_s=age, latency_frames=int(frame.latency_frames), vehicle_only=only,
    )
