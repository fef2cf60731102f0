"""Write recorded frames to an MCAP file for Foxglove, with the ``mcap`` package's writer.

Every message is JSON with a JSON Schema (:mod:`letvic.viz.record.foxglove_schemas`), logged at the
vehicle sweep time (``log_time`` = ``publish_time``, nanoseconds). Frames: "map" (the shifted world
frame of :mod:`letvic.viz.record.content`) and "vehicle_lidar".

Topics (schema):

- ``/tf`` (``foxglove.FrameTransform``): map -> vehicle_lidar, the ego pose.
- ``/ego/pose`` (``foxglove.PoseInFrame``): the same pose, as a pose in "map".
- ``/vehicle/points``, ``/infrastructure/points`` (``foxglove.PointCloud``, frame "vehicle_lidar"):
  float32 x, y, z, intensity and uint8 red, green, blue, alpha (one colour per side; Foxglove's
  "RGBA (separate fields)" colour mode shows it); the infrastructure cloud has no points on frames
  without one.
- ``/gt/boxes``, ``/tracks/boxes`` (``foxglove.SceneUpdate``): one entity per box (a cube, and for tracks
  a text label "track id, class, score" and the metadata ``track_id``, ``class``, ``score``); each
  update first deletes the topic's previous entities.
- ``/tracks/trajectories`` (``foxglove.SceneUpdate``): one line strip per current track.
- ``/letvic/frame`` (``letvic.FrameInfo``): the frame's ids, ``latency_s``, ``message_age_s``,
  ``vehicle_only`` and counts (plot them in Foxglove's Plot panel).
"""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np

from letvic.errors import ConfigError
from letvic.viz.record import INSTALL_HINT
from letvic.viz.record.content import GT_RGB, INFRASTRUCTURE_RGB, VEHICLE_RGB, RecordedBoxes, RecordedFrame, track_rgb
from letvic.viz.record.foxglove_schemas import DELETE_ALL, FLOAT32, LINE_STRIP, UINT8, schema_bytes

MAP_FRAME = "map"
LIDAR_FRAME = "vehicle_lidar"

#: topic -> schema name, in the order the channels are registered
TOPICS: dict[str, str] = {
    "/tf": "foxglove.FrameTransform",
    "/ego/pose": "foxglove.PoseInFrame",
    "/vehicle/points": "foxglove.PointCloud",
    "/infrastructure/points": "foxglove.PointCloud",
    "/gt/boxes": "foxglove.SceneUpdate",
    "/tracks/boxes": "foxglove.SceneUpdate",
    "/tracks/trajectories": "foxglove.SceneUpdate",
    "/letvic/frame": "letvic.FrameInfo",
}

#: bytes per point of the clouds: 4 float32 (x, y, z, intensity) + 4 uint8 (red, green, blue, alpha)
POINT_STRIDE = 20
_POINT_FIELDS = [{"name": n, "offset": 4 * i, "type": FLOAT32} for i, n in enumerate(("x", "y", "z", "intensity"))] + [
    {"name": n, "offset": 16 + i, "type": UINT8} for i, n in enumerate(("red", "green", "blue", "alpha"))]
_POINT_DTYPE = np.dtype([("xyzi", "<f4", (4,)), ("rgba", "u1", (4,))])


def import_mcap_writer():
    """``mcap.writer``; ``ConfigError`` naming the extra when the mcap package is not installed."""
    try:
        import mcap.writer
    except ImportError as exc:
        raise ConfigError(f"an MCAP recording (.mcap) needs the mcap package, which is not installed ({exc}); "
                          f"install the extra: {INSTALL_HINT}") from None
    return mcap.writer


def nanoseconds(seconds: float) -> int:
    """A timestamp in seconds as integer nanoseconds, rounded to the microsecond (SPD stores microseconds)."""
    return int(round(seconds * 1e6)) * 1000


def _time(seconds: float) -> dict:
    ns = nanoseconds(seconds)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat_xyzw(q) -> dict:
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def _rgba(rgb, alpha: float) -> dict:
    return {"r": rgb[0] / 255.0, "g": rgb[1] / 255.0, "b": rgb[2] / 255.0, "a": float(alpha)}


_IDENTITY_POSE = {"position": _vec((0, 0, 0)), "orientation": _quat_xyzw((0, 0, 0, 1))}


def _pose_of(T: np.ndarray) -> dict:
    from letvic.data.quaternion import quaternion_from_rotation

    w, x, y, z = quaternion_from_rotation(T[:3, :3])
    return {"position": _vec(T[:3, 3]), "orientation": _quat_xyzw((x, y, z, w))}


def point_cloud(points: np.ndarray, rgb: tuple[int, int, int], timestamp: float) -> dict:
    """A ``foxglove.PointCloud`` of (N, 4) float32 x, y, z, intensity points in "vehicle_lidar"."""
    packed = np.zeros(len(points), dtype=_POINT_DTYPE)
    packed["xyzi"] = np.asarray(points, dtype=np.float32)[:, :4]
    packed["rgba"] = (*rgb, 255)
    return {"timestamp": _time(timestamp), "frame_id": LIDAR_FRAME, "pose": _IDENTITY_POSE,
            "point_stride": POINT_STRIDE, "fields": _POINT_FIELDS,
            "data": base64.b64encode(packed.tobytes()).decode("ascii")}


def _entity(entity_id: str, timestamp: float, **primitives) -> dict:
    out = {"timestamp": _time(timestamp), "frame_id": LIDAR_FRAME, "id": entity_id,
           "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        out[kind] = primitives.get(kind, [])
    return out


def box_update(boxes: RecordedBoxes, prefix: str, timestamp: float, fixed: tuple[int, int, int] | None) -> dict:
    """A ``foxglove.SceneUpdate`` replacing the topic's entities by one cube (and label) per box."""
    colours = boxes.rgb(fixed)
    quats = boxes.quaternions_xyzw()
    labels = boxes.labels()
    b = boxes.boxes
    entities = []
    for i in range(len(boxes)):
        pose = {"position": _vec(b.center[i]), "orientation": _quat_xyzw(quats[i])}
        cube = {"pose": pose, "size": _vec(b.size[i]), "color": _rgba(colours[i], 0.35)}
        top = {"position": _vec(b.center[i] + np.array([0.0, 0.0, b.size[i, 2] / 2 + 0.3])),
               "orientation": _quat_xyzw((0, 0, 0, 1))}
        text = {"pose": top, "billboard": True, "font_size": 14.0, "scale_invariant": True,
                "color": _rgba(colours[i], 1.0), "text": labels[i]}
        tid = str(boxes.track_id[i])
        entity = _entity(f"{prefix}/{tid or i}", timestamp, cubes=[cube], texts=[text])
        entity["metadata"] = [{"key": "track_id", "value": tid}, {"key": "class", "value": str(boxes.class_name[i])}]
        if not np.isnan(boxes.score[i]):
            entity["metadata"].append({"key": "score", "value": f"{float(boxes.score[i]):.4f}"})
        entities.append(entity)
    return {"deletions": [{"timestamp": _time(timestamp), "type": DELETE_ALL, "id": ""}], "entities": entities}


def trajectory_update(trails: dict[str, np.ndarray], timestamp: float) -> dict:
    """A ``foxglove.SceneUpdate`` replacing the topic's entities by one line strip per track."""
    entities = []
    for tid, pts in trails.items():
        line = {"type": LINE_STRIP, "pose": _IDENTITY_POSE, "thickness": 0.15, "scale_invariant": False,
                "points": [_vec(p) for p in pts], "color": _rgba(track_rgb(tid), 1.0), "colors": [], "indices": []}
        entities.append(_entity(f"trajectory/{tid}", timestamp, lines=[line]))
    return {"deletions": [{"timestamp": _time(timestamp), "type": DELETE_ALL, "id": ""}], "entities": entities}


def frame_info(frame: RecordedFrame) -> dict:
    """The ``letvic.FrameInfo`` message of a frame."""
    return {
        "timestamp": _time(frame.timestamp), "sequence_id": frame.sequence_id, "frame_id": frame.frame_id,
        "infrastructure_frame_id": frame.infrastructure_frame_id, "vehicle_only": bool(frame.vehicle_only),
        "latency_s": frame.latency_s, "message_age_s": frame.message_age_s, "latency_frames": int(frame.latency_frames),
        "vehicle_points": int(len(frame.vehicle_points)),
        "infrastructure_points": int(len(frame.infrastructure_points)),
        "gt_boxes": len(frame.gt), "predicted_boxes": len(frame.predictions), "map_origin": _vec(frame.map_origin),
    }


class McapFile:
    """A ``.mcap`` file being written, one :class:`RecordedFrame` at a time.

    Args:
        path: the file to write (created or replaced).
    """

    def __init__(self, path: str | Path) -> None:
        writer_module = import_mcap_writer()
        from letvic import __version__

        self.path = Path(path)
        self._stream = open(self.path, "wb")
        try:
            self._writer = writer_module.Writer(self._stream, compression=writer_module.CompressionType.ZSTD)
            self._writer.start(profile="", library=f"letvic {__version__}")
            schema_ids = {name: self._writer.register_schema(name=name, encoding="jsonschema", data=schema_bytes(name))
                          for name in dict.fromkeys(TOPICS.values())}
            self._channels = {topic: self._writer.register_channel(topic=topic, message_encoding="json",
                                                                   schema_id=schema_ids[name])
                              for topic, name in TOPICS.items()}
        except BaseException:
            self._stream.close()
            raise
        self._sequence = 0
        self._closed = False

    def _add(self, topic: str, message: dict, log_time: int) -> None:
        self._sequence += 1
        data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode("utf-8")
        self._writer.add_message(self._channels[topic], log_time=log_time, data=data, publish_time=log_time,
                                 sequence=self._sequence)

    def write(self, frame: RecordedFrame) -> None:
        """Write one frame's messages at its vehicle timestamp."""
        t = frame.timestamp
        ns = nanoseconds(t)
        pose = _pose_of(frame.T_map_from_lidar)
        self._add("/tf", {"timestamp": _time(t), "parent_frame_id": MAP_FRAME, "child_frame_id": LIDAR_FRAME,
                          "translation": pose["position"], "rotation": pose["orientation"]}, ns)
        self._add("/ego/pose", {"timestamp": _time(t), "frame_id": MAP_FRAME, "pose": pose}, ns)
        self._add("/vehicle/points", point_cloud(frame.vehicle_points, VEHICLE_RGB, t), ns)
        self._add("/infrastructure/points", point_cloud(frame.infrastructure_points, INFRASTRUCTURE_RGB, t), ns)
        self._add("/gt/boxes", box_update(frame.gt, "gt", t, GT_RGB), ns)
        self._add("/tracks/boxes", box_update(frame.predictions, "track", t, None), ns)
        self._add("/tracks/trajectories", trajectory_update(frame.trails, t), ns)
        self._add("/letvic/frame", frame_info(frame), ns)

    def close(self) -> None:
        """Write the summary and close the file."""
        if not self._closed:
            try:
                self._writer.finish()
            finally:
                self._stream.close()
                self._closed = True
