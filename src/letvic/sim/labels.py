"""Labels and calibration errors of the simulated dataset, as the real V2X-Seq-SPD has them.

- Per-side labels: an actor is labelled by a side when that sensor returned at least ``min_points``
  points on it (points exist only within the sensor's range); boxes in that side's LiDAR frame, with
  per-side track ids stable over the sequence and ``occluded_state`` from the visible fraction.
- Cooperative labels: the union of both sides, boxes in the vehicle LiDAR frame at vehicle time
  (true pose), with from_side, the per-side track ids and a cooperative track id of its own.
- Calibration error: the written virtuallidar_to_world is the truth rotated about the sensor and
  shifted; ``system_error_offset`` is a partial, noisy estimate of the resulting offset.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass, field

import numpy as np

from letvic.data.classes import ClassMapping
from letvic.data.structures import ObjectLabels
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import compose, invert, make_transform, rotation_z, transform_points

_TOKEN_NS = uuid.UUID("6c657476-6963-0000-4000-800000000000")


def label_token(side: str, frame_id: str, track_id: str) -> str:
    """A deterministic label token (a UUID string) for one object in one frame of one side."""
    return str(uuid.uuid5(_TOKEN_NS, f"{side}/{frame_id}/{track_id}"))


def occluded_state(visible_fraction: np.ndarray) -> np.ndarray:
    """SPD occluded_state (0 not, 1 partly, 2 mostly, 3 almost fully occluded) from the visible share."""
    f = np.asarray(visible_fraction, dtype=np.float64)
    return np.where(f >= 0.8, 0, np.where(f >= 0.5, 1, np.where(f >= 0.2, 2, 3))).astype(np.int64)


@dataclass
class TrackIdBook:
    """Assigns track-id strings ("000042") to actor uids on first sight; ids stay stable afterwards.

    Attributes:
        next_id: the next free number (shared over a dataset so ids are unique across sequences).
    """

    next_id: int = 0
    ids: dict[int, str] = field(default_factory=dict)

    def get(self, uid: int) -> str:
        tid = self.ids.get(int(uid))
        if tid is None:
            tid = f"{self.next_id:06d}"
            self.ids[int(uid)] = tid
            self.next_id += 1
        return tid

    def new_sequence(self) -> None:
        """Forget the uid mapping (uids restart per sequence) but keep numbering."""
        self.ids = {}


@dataclass
class SideObservation:
    """What one side labelled in one frame.

    Attributes:
        uid: (N,) actor ids labelled; labels: the ObjectLabels (boxes in that side's LiDAR frame).
    """

    uid: np.ndarray
    labels: ObjectLabels


def side_labels(boxes: Boxes3D, uid: np.ndarray, spd_type: np.ndarray, points: np.ndarray, unoccluded: np.ndarray,
                truncated: np.ndarray, min_points: int, book: TrackIdBook, side: str, frame_id: str,
                mapping: ClassMapping = ClassMapping()) -> SideObservation:
    """Labels of one side for one sweep.

    Args:
        boxes: (N) candidate actor boxes in the side's LiDAR frame.
        uid, spd_type: (N,) actor ids and types.
        points: (N,) returns on each actor; unoccluded: (N,) rays that would hit it without occluders.
        truncated: (N,) bool, the actor reaches out of the field of view.
        min_points: labelling threshold.
        book: this side's track-id book.
        side: "veh" or "inf" (for tokens); frame_id: the sweep's frame id.
    """
    keep = np.flatnonzero(points >= min_points)
    tids = np.array([book.get(u) for u in uid[keep]], dtype=object)
    vis = points[keep] / np.maximum(unoccluded[keep], 1)
    labels = ObjectLabels(
        boxes=boxes.select(keep),
        spd_type=spd_type[keep],
        class_name=np.array([mapping.class_of(t) or "" for t in spd_type[keep]], dtype=object),
        track_id=tids,
        token=np.array([label_token(side, frame_id, t) for t in tids], dtype=object),
        occluded_state=occluded_state(vis / 0.95),
        truncated_state=truncated[keep].astype(np.int64),
    )
    return SideObservation(uid[keep].astype(np.int64), labels)


def cooperative_labels(boxes_at_tv: Boxes3D, uid_at_tv: np.ndarray, spd_type_at_tv: np.ndarray,
                       vehicle: SideObservation, infrastructure: SideObservation | None, exclude_uid: int,
                       book: TrackIdBook, frame_id: str, mapping: ClassMapping = ClassMapping()) -> ObjectLabels:
    """The union of both sides' labels, boxes at vehicle time in the vehicle LiDAR frame.

    Args:
        boxes_at_tv: all actors present at vehicle time, true boxes in "vehicle_lidar".
        uid_at_tv, spd_type_at_tv: their ids and types.
        vehicle, infrastructure: the sides' observations (infrastructure None when absent).
        exclude_uid: the ego car (never a cooperative label).
        book: the cooperative track-id book.
        frame_id: the vehicle frame id (for tokens).
    """
    veh_pos = {int(u): i for i, u in enumerate(vehicle.uid)}
    inf_pos = {int(u): i for i, u in enumerate(infrastructure.uid)} if infrastructure is not None else {}
    idx, from_side, vt, it, occ, trunc = [], [], [], [], [], []
    for j, u in enumerate(uid_at_tv):
        u = int(u)
        if u == exclude_uid or (u not in veh_pos and u not in inf_pos):
            continue
        idx.append(j)
        in_v, in_i = u in veh_pos, u in inf_pos
        from_side.append("veh_inf" if in_v and in_i else ("veh" if in_v else "inf"))
        vt.append(str(vehicle.labels.track_id[veh_pos[u]]) if in_v else "-1")
        it.append(str(infrastructure.labels.track_id[inf_pos[u]]) if in_i else "-1")
        src = vehicle.labels if in_v else infrastructure.labels
        k = veh_pos[u] if in_v else inf_pos[u]
        occ.append(int(src.occluded_state[k]))
        trunc.append(int(src.truncated_state[k]))
    idx_a = np.asarray(idx, dtype=np.int64)
    tids = np.array([book.get(int(uid_at_tv[j])) for j in idx_a], dtype=object)
    types = spd_type_at_tv[idx_a]
    return ObjectLabels(
        boxes=boxes_at_tv.select(idx_a),
        spd_type=types,
        class_name=np.array([mapping.class_of(t) or "" for t in types], dtype=object),
        track_id=tids,
        token=np.array([label_token("coop", frame_id, t) for t in tids], dtype=object),
        occluded_state=np.asarray(occ, dtype=np.int64),
        truncated_state=np.asarray(trunc, dtype=np.int64),
        from_side=np.asarray(from_side, dtype=object),
        veh_track_id=np.asarray(vt, dtype=object),
        inf_track_id=np.asarray(it, dtype=object),
    )


@dataclass(frozen=True)
class CalibrationError:
    """A per-sequence error of the written infrastructure pose.

    Attributes:
        yaw_rad: rotation error about the sensor's vertical axis (radians).
        translation_m: (2,) ground-plane shift in the world (metres).
    """

    yaw_rad: float
    translation_m: np.ndarray

    @classmethod
    def draw(cls, rng: np.random.Generator, magnitude_m: float, magnitude_deg: float) -> CalibrationError:
        """Magnitude uniform in [0.3, 1] x ``magnitude_m`` in a uniform direction; yaw in +-``magnitude_deg``."""
        r = rng.uniform(0.3, 1.0) * magnitude_m
        a = rng.uniform(-np.pi, np.pi)
        yaw = np.deg2rad(rng.uniform(-1.0, 1.0) * magnitude_deg)
        return cls(float(yaw), np.array([r * np.cos(a), r * np.sin(a)]))

    def apply(self, T_world_from_inf: np.ndarray) -> np.ndarray:
        """The erroneous pose written to disk: the true one turned about the sensor, then shifted."""
        shift = make_transform(np.eye(3), [self.translation_m[0], self.translation_m[1], 0.0])
        return compose(shift, T_world_from_inf, make_transform(rotation_z(self.yaw_rad), [0.0, 0.0, 0.0]))


def system_error_offset(T_world_from_veh_true: np.ndarray, T_world_from_veh_written: np.ndarray,
                        T_world_from_inf_true: np.ndarray, T_world_from_inf_written: np.ndarray,
                        reference_inf: np.ndarray, fraction: float, noise_world: np.ndarray) -> tuple[float, float]:
    """A provider's partial correction (dx, dy) in the vehicle LiDAR frame.

    The exact correction at ``reference_inf`` (a point of interest, in the infrastructure frame) is
    ``true - written`` position in the vehicle frame; the offset is ``fraction`` of it plus
    ``noise_world`` (2,) rotated into the vehicle frame.
    """
    p = np.asarray(reference_inf, dtype=np.float64).reshape(1, 3)
    true_v = transform_points(compose(invert(T_world_from_veh_true), T_world_from_inf_true), p)[0]
    written_v = transform_points(compose(invert(T_world_from_veh_written), T_world_from_inf_written), p)[0]
    R = T_world_from_veh_written[:3, :3].T
    noise_v = R @ np.array([noise_world[0], noise_world[1], 0.0])
    d = fraction * (true_v - written_v) + noise_v
    return float(d[0]), float(d[1])
