"""JSON Schemas of the Foxglove message types a ``.mcap`` recording uses, plus letvic's per-frame status.

Foxglove publishes its schemas (``foxglove.PointCloud``, ``foxglove.SceneUpdate``, ...) as protobuf,
ROS and JSON Schema definitions; with MCAP's ``jsonschema`` schema encoding a message is a JSON object
whose field names and meanings are Foxglove's, and Foxglove's 3-D panel draws it by its schema name.
Written here from Foxglove's published field list (only the message types used), so that no protobuf
toolchain is needed. Conventions of the JSON encoding: times are ``{"sec", "nsec"}``, enums are their
integer values, ``bytes`` fields are base64 strings.
"""

from __future__ import annotations

import json

#: numeric element types of ``foxglove.PackedElementField.type`` (Foxglove's ``NumericType``)
UINT8, FLOAT32 = 1, 7
#: ``foxglove.SceneEntityDeletion.type``: remove every entity of the topic
DELETE_ALL = 1
#: ``foxglove.LinePrimitive.type``
LINE_STRIP = 0


def _number() -> dict:
    return {"type": "number"}


def _integer(minimum: int | None = 0) -> dict:
    return {"type": "integer"} if minimum is None else {"type": "integer", "minimum": minimum}


def _object(title: str, properties: dict, description: str = "") -> dict:
    out = {"title": title, "type": "object", "properties": properties}
    if description:
        out["description"] = description
    return out


def _array(items: dict) -> dict:
    return {"type": "array", "items": items}


def _time() -> dict:
    return _object("time", {"sec": _integer(), "nsec": _integer()}, "Timestamp of the message")


def _duration() -> dict:
    return _object("duration", {"sec": _integer(None), "nsec": _integer()}, "Lifetime (0: until replaced)")


def _xyz(title: str) -> dict:
    return _object(title, {"x": _number(), "y": _number(), "z": _number()})


def _quaternion() -> dict:
    return _object("foxglove.Quaternion", {"x": _number(), "y": _number(), "z": _number(), "w": _number()})


def _pose() -> dict:
    return _object("foxglove.Pose", {"position": _xyz("foxglove.Vector3"), "orientation": _quaternion()})


def _color() -> dict:
    return _object("foxglove.Color", {"r": _number(), "g": _number(), "b": _number(), "a": _number()},
                   "RGBA in [0, 1]")


FRAME_TRANSFORM = _object("foxglove.FrameTransform", {
    "timestamp": _time(),
    "parent_frame_id": {"type": "string"},
    "child_frame_id": {"type": "string"},
    "translation": _xyz("foxglove.Vector3"),
    "rotation": _quaternion(),
}, "A transform between two reference frames in 3D space")

POSE_IN_FRAME = _object("foxglove.PoseInFrame", {
    "timestamp": _time(),
    "frame_id": {"type": "string"},
    "pose": _pose(),
}, "A timestamped pose for an object or reference frame in 3D space")

POINT_CLOUD = _object("foxglove.PointCloud", {
    "timestamp": _time(),
    "frame_id": {"type": "string"},
    "pose": _pose(),
    "point_stride": _integer(),
    "fields": _array(_object("foxglove.PackedElementField", {
        "name": {"type": "string"},
        "offset": _integer(),
        "type": _integer(),
    })),
    "data": {"type": "string", "contentEncoding": "base64"},
}, "A collection of N-dimensional points, which may contain additional fields with information like normals, "
   "intensity, etc.")

_CUBE = _object("foxglove.CubePrimitive", {"pose": _pose(), "size": _xyz("foxglove.Vector3"), "color": _color()})
_LINE = _object("foxglove.LinePrimitive", {
    "type": _integer(),
    "pose": _pose(),
    "thickness": _number(),
    "scale_invariant": {"type": "boolean"},
    "points": _array(_xyz("foxglove.Point3")),
    "color": _color(),
    "colors": _array(_color()),
    "indices": _array(_integer()),
})
_TEXT = _object("foxglove.TextPrimitive", {
    "pose": _pose(),
    "billboard": {"type": "boolean"},
    "font_size": _number(),
    "scale_invariant": {"type": "boolean"},
    "color": _color(),
    "text": {"type": "string"},
})

SCENE_UPDATE = _object("foxglove.SceneUpdate", {
    "deletions": _array(_object("foxglove.SceneEntityDeletion", {
        "timestamp": _time(), "type": _integer(), "id": {"type": "string"}})),
    "entities": _array(_object("foxglove.SceneEntity", {
        "timestamp": _time(),
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _duration(),
        "frame_locked": {"type": "boolean"},
        "metadata": _array(_object("foxglove.KeyValuePair", {"key": {"type": "string"}, "value": {"type": "string"}})),
        "arrows": _array({"type": "object"}),
        "cubes": _array(_CUBE),
        "spheres": _array({"type": "object"}),
        "cylinders": _array({"type": "object"}),
        "lines": _array(_LINE),
        "triangles": _array({"type": "object"}),
        "texts": _array(_TEXT),
        "models": _array({"type": "object"}),
    })),
}, "An update to the entities displayed in a 3D scene")

FRAME_INFO = _object("letvic.FrameInfo", {
    "timestamp": _time(),
    "sequence_id": {"type": "string"},
    "frame_id": {"type": "string"},
    "infrastructure_frame_id": {"type": "string", "description": "\"\" when the frame has none"},
    "vehicle_only": {"type": "boolean", "description": "the model ran without infrastructure input"},
    "latency_s": {"type": ["number", "null"], "description": "vehicle minus infrastructure sweep time (s)"},
    "message_age_s": {"type": ["number", "null"], "description": "age of the infrastructure message used (s)"},
    "latency_frames": _integer(),
    "vehicle_points": _integer(),
    "infrastructure_points": _integer(),
    "gt_boxes": _integer(),
    "predicted_boxes": _integer(),
    "map_origin": _xyz("letvic.Vector3"),
}, "letvic: what one vehicle frame of a run used (plot latency_s / message_age_s / vehicle_only)")

#: schema name -> JSON Schema
SCHEMAS: dict[str, dict] = {s["title"]: s for s in (FRAME_TRANSFORM, POSE_IN_FRAME, POINT_CLOUD, SCENE_UPDATE,
                                                    FRAME_INFO)}


def schema_bytes(name: str) -> bytes:
    """The UTF-8 JSON text of schema ``name`` (an MCAP schema record's data)."""
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode("utf-8")
