"""What detectors and trackers output for one frame: ``Detections`` and ``TrackedObjects``.

Both wrap a :class:`letvic.geometry.Boxes3D` (which carries its frame name) plus per-box arrays of
the same length N. Detections come from any detector (PointPillars, LET-VIC's queries) and feed
:class:`letvic.baselines.ab3dmot.tracker.AB3DMOT`; tracked objects are what LET-VIC's
``StepOutput.tracked_objects`` and AB3DMOT report, and what results files are written from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from letvic.data.classes import ClassMapping
from letvic.geometry.boxes import Boxes3D


def _names(values, n: int, what: str) -> np.ndarray:
    arr = np.asarray(list(values), dtype=object).reshape(-1)
    if arr.shape[0] != n:
        raise ValueError(f"{what}: expected {n} class names (one per box), got {arr.shape[0]}")
    if not all(isinstance(v, str) for v in arr):
        raise ValueError(f"{what}: class names must be str")
    return arr


def _floats(values, n: int, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if arr.shape[0] != n:
        raise ValueError(f"{what}: expected {n} scores (one per box), got {arr.shape[0]}")
    return arr


@dataclass(frozen=True)
class Detections:
    """The detected objects of one frame.

    Attributes:
        boxes: N boxes in the frame named by ``boxes.frame`` (usually "vehicle_lidar").
        class_names: (N,) object array of class names ("car", "pedestrian", ...).
        scores: (N,) float64 confidences in [0, 1].
    """

    boxes: Boxes3D
    class_names: np.ndarray
    scores: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.boxes)
        object.__setattr__(self, "class_names", _names(self.class_names, n, "Detections"))
        object.__setattr__(self, "scores", _floats(self.scores, n, "Detections"))

    @classmethod
    def empty(cls, frame: str = "vehicle_lidar") -> Detections:
        return cls(Boxes3D.empty(frame), np.zeros(0, dtype=object), np.zeros(0))

    @classmethod
    def from_class_indices(
        cls, boxes: Boxes3D, labels: np.ndarray, scores: np.ndarray, classes: tuple[str, ...] | None = None
    ) -> Detections:
        """Detections from integer class labels (as detectors output them).

        Args:
            boxes: N boxes. labels: (N,) int indices into ``classes``. scores: (N,) confidences.
            classes: the ordered class list (default: ``ClassMapping().classes``, LET-VIC's four).

        Raises:
            ValueError: if a label is outside ``classes``.
        """
        names = ClassMapping().classes if classes is None else tuple(classes)
        idx = np.asarray(labels, dtype=np.int64).reshape(-1)
        bad = idx[(idx < 0) | (idx >= len(names))]
        if bad.size:
            raise ValueError(f"class labels {sorted(set(bad.tolist()))} are outside classes {names}")
        return cls(boxes, np.array([names[i] for i in idx], dtype=object), scores)

    def __len__(self) -> int:
        return len(self.boxes)

    def select(self, index: np.ndarray) -> Detections:
        """Subset by boolean mask or integer indices."""
        return Detections(self.boxes.select(index), self.class_names[index], self.scores[index])

    def transform(self, T_dst_from_src: np.ndarray, dst_frame: str) -> Detections:
        """The same detections expressed in ``dst_frame`` (see :meth:`Boxes3D.transform`)."""
        return Detections(self.boxes.transform(T_dst_from_src, dst_frame), self.class_names, self.scores)


@dataclass(frozen=True)
class TrackedObjects:
    """The confirmed tracks a tracker reports for one frame.

    Attributes:
        boxes: N filtered boxes (Kalman posterior) in the tracking frame; ``velocity`` is the
            filter's ground-plane velocity in m/s in that frame.
        class_names: (N,) object array of class names.
        scores: (N,) float64: the score of the detection each track was updated with this frame.
        track_ids: (N,) int64 track identities, unique within one tracker run (all classes share
            one counter), starting at 1.
    """

    boxes: Boxes3D
    class_names: np.ndarray
    scores: np.ndarray
    track_ids: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.boxes)
        object.__setattr__(self, "class_names", _names(self.class_names, n, "TrackedObjects"))
        object.__setattr__(self, "scores", _floats(self.scores, n, "TrackedObjects"))
        ids = np.asarray(self.track_ids, dtype=np.int64).reshape(-1)
        if ids.shape[0] != n:
            raise ValueError(f"TrackedObjects: expected {n} track ids (one per box), got {ids.shape[0]}")
        object.__setattr__(self, "track_ids", ids)

    @classmethod
    def empty(cls, frame: str = "vehicle_lidar") -> TrackedObjects:
        return cls(Boxes3D.empty(frame), np.zeros(0, dtype=object), np.zeros(0), np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.boxes)

    def select(self, index: np.ndarray) -> TrackedObjects:
        """Subset by boolean mask or integer indices."""
        return TrackedObjects(
            self.boxes.select(index), self.class_names[index], self.scores[index], self.track_ids[index]
        )

    def transform(self, T_dst_from_src: np.ndarray, dst_frame: str) -> TrackedObjects:
        """The same tracks expressed in ``dst_frame`` (see :meth:`Boxes3D.transform`)."""
        return TrackedObjects(
            self.boxes.transform(T_dst_from_src, dst_frame), self.class_names, self.scores, self.track_ids
        )
