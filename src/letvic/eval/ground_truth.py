"""Ground truth for evaluation: the cooperative labels of a split, in the world frame.

:func:`build_ground_truth` takes any iterable of :class:`~letvic.data.structures.CooperativeFrame`
(from the SPD reader, the simulator, or a test) and keeps, per vehicle frame (= sample token):

- the cooperative GT boxes moved from "vehicle_lidar" to "world" with ``T_world_from_lidar``
  (vehicle LiDAR -> NovAtel -> world);
- the ego origin: the translation of ``T_world_from_ego`` (the NovAtel pose), from which the
  protocol's class ranges are measured (range filtering happens at evaluation, see
  :mod:`letvic.eval.filtering`, identically for GT and predictions);
- the sequence id and timestamp (tracks are per sequence, in time order).

Documented fallbacks, each counted in :class:`GroundTruthStats`: boxes of classes outside the
protocol are dropped; boxes with a non-positive or non-finite size are dropped (the devkit refuses
them); a track id repeated within one frame (known SPD label noise) gets a ``#k`` suffix on its
repeats so that the tracking metrics see distinct objects.

GT velocities: SPD labels carry none, so, when ``estimate_velocity`` is on, each GT box gets the
velocity nuScenes derives for its annotations (``box_velocity``): the world-frame centre difference
to the previous and next box of the same track in the sequence (one-sided at the ends) divided by
the time difference; NaN when the track has a single box or the gap exceeds 1.5 s (3 s for the
two-sided difference). NaN GT velocities are ignored by the devkit's AVE.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from letvic.data.structures import CooperativeFrame
from letvic.eval.filtering import in_class_range
from letvic.eval.protocol import SPD_NUSCENES_V1, EvalProtocol
from letvic.eval.results import SampleBoxes
from letvic.geometry.boxes import Boxes3D

#: nuScenes' ``box_velocity`` limit on the time between two annotations (seconds).
MAX_VELOCITY_TIME_DIFF_S = 1.5


@dataclass(frozen=True)
class GroundTruthFrame:
    """The GT of one vehicle frame, in the world frame.

    Attributes:
        sample_token: the vehicle frame id.
        sequence_id: the sequence (the devkit's "scene") it belongs to.
        timestamp: vehicle point-cloud time in seconds.
        ego_translation: (3,) the ego NovAtel origin in the world (metres).
        boxes: the N GT boxes, frame "world" (velocity: see the module docstring).
        class_name: (N,) object array of protocol class names.
        track_id: (N,) object array of track ids, unique within the frame.
        from_side: (N,) object array, which side labelled each box: "veh", "inf" or "veh_inf" (cooperative
            labels), "" where the labels do not say.
    """

    sample_token: str
    sequence_id: str
    timestamp: float
    ego_translation: np.ndarray
    boxes: Boxes3D
    class_name: np.ndarray
    track_id: np.ndarray
    from_side: np.ndarray

    def __len__(self) -> int:
        return len(self.boxes)

    def select(self, keep: np.ndarray) -> GroundTruthFrame:
        """The frame with the boxes ``keep`` ((N,) bool or indices) selects."""
        return replace(self, boxes=self.boxes.select(keep), class_name=self.class_name[keep],
                       track_id=self.track_id[keep], from_side=self.from_side[keep])

    def in_class_range(self, class_range: Mapping[str, float]) -> GroundTruthFrame:
        """The frame with only its boxes of a class in ``class_range`` (class -> metres) strictly inside that
        range of the ego origin (:func:`letvic.eval.filtering.in_class_range`)."""
        return self.select(in_class_range(self.boxes, self.class_name, self.ego_translation, class_range))

    def as_sample_boxes(self) -> SampleBoxes:
        """The GT as :class:`SampleBoxes` (score -1, the devkit's GT convention)."""
        return SampleBoxes(self.sample_token, self.boxes, self.class_name, np.full(len(self), -1.0), self.track_id)


@dataclass
class GroundTruthStats:
    """What :func:`build_ground_truth` dropped or changed (each a documented fallback)."""

    frames: int = 0
    boxes: int = 0
    dropped_unknown_class: int = 0
    dropped_bad_size: int = 0
    renamed_duplicate_track_ids: int = 0


@dataclass
class GroundTruth:
    """The GT of one split: frames keyed by sample token, each sequence in time order.

    Attributes:
        frames: sample token -> frame, grouped by sequence, oldest first within a sequence.
        protocol: the protocol whose classes were kept.
        stats: counts of the fallbacks applied.
    """

    frames: dict[str, GroundTruthFrame]
    protocol: EvalProtocol = SPD_NUSCENES_V1
    stats: GroundTruthStats = field(default_factory=GroundTruthStats)

    @property
    def sample_tokens(self) -> list[str]:
        return list(self.frames)

    @property
    def num_boxes(self) -> int:
        return sum(len(f) for f in self.frames.values())

    def sequences(self) -> dict[str, list[str]]:
        """Sequence id -> its sample tokens in time order."""
        out: dict[str, list[str]] = defaultdict(list)
        for token, frame in self.frames.items():
            out[frame.sequence_id].append(token)
        return dict(out)

    def __len__(self) -> int:
        return len(self.frames)

    def in_class_range(self, class_range: Mapping[str, float]) -> GroundTruth:
        """The same frames, each with only its boxes inside their class's range
        (:meth:`GroundTruthFrame.in_class_range`)."""
        return GroundTruth({t: f.in_class_range(class_range) for t, f in self.frames.items()}, self.protocol,
                           self.stats)


def _unique_track_ids(track_id: np.ndarray) -> tuple[np.ndarray, int]:
    seen: dict[str, int] = {}
    out = track_id.copy()
    renamed = 0
    for i, t in enumerate(track_id):
        k = seen.get(t, 0)
        if k:
            out[i] = f"{t}#{k}"
            renamed += 1
        seen[t] = k + 1
    return out, renamed


def _estimate_velocities(frames: list[GroundTruthFrame]) -> list[GroundTruthFrame]:
    """nuScenes ``box_velocity`` for every box of one sequence (frames in time order)."""
    index: dict[str, list[tuple[int, int]]] = defaultdict(list)  # track -> [(frame idx, box idx)]
    for fi, f in enumerate(frames):
        for bi, t in enumerate(f.track_id):
            index[t].append((fi, bi))
    velocities = [np.full((len(f), 2), np.nan) for f in frames]
    for occurrences in index.values():
        for k, (fi, bi) in enumerate(occurrences):
            has_prev, has_next = k > 0, k + 1 < len(occurrences)
            if not (has_prev or has_next):
                continue
            first = occurrences[k - 1] if has_prev else (fi, bi)
            last = occurrences[k + 1] if has_next else (fi, bi)
            dt = frames[last[0]].timestamp - frames[first[0]].timestamp
            limit = MAX_VELOCITY_TIME_DIFF_S * (2 if has_prev and has_next else 1)
            if dt <= 0 or dt > limit:
                continue
            dpos = frames[last[0]].boxes.center[last[1], :2] - frames[first[0]].boxes.center[first[1], :2]
            velocities[fi][bi] = dpos / dt
    out = []
    for f, v in zip(frames, velocities):
        b = f.boxes
        boxes = Boxes3D(b.center, b.size, b.yaw, v, b.frame)
        out.append(replace(f, boxes=boxes))
    return out


def build_ground_truth(
    frames: Iterable[CooperativeFrame],
    protocol: EvalProtocol = SPD_NUSCENES_V1,
    estimate_velocity: bool = True,
) -> GroundTruth:
    """World-frame GT of the given cooperative frames (see the module docstring).

    Args:
        frames: cooperative frames of one split; ``frame.gt`` boxes are in "vehicle_lidar".
        protocol: its detection classes are kept.
        estimate_velocity: give GT boxes nuScenes-style finite-difference velocities (otherwise the
            labels' own velocities, transformed to the world frame, are kept).

    Raises:
        ValueError: a sample token (vehicle frame id) appears twice, or GT boxes are not in
            "vehicle_lidar".
    """
    stats = GroundTruthStats()
    keep_classes = set(protocol.detection_classes)
    by_sequence: dict[str, list[GroundTruthFrame]] = defaultdict(list)
    seen: set[str] = set()
    for cf in frames:
        token = cf.frame_id
        if token in seen:
            raise ValueError(f"vehicle frame {token} appears twice in the evaluated frames")
        seen.add(token)
        gt = cf.gt
        if gt.boxes.frame != "vehicle_lidar":
            raise ValueError(f"frame {token}: GT boxes must be in 'vehicle_lidar', got {gt.boxes.frame!r}")
        known = np.array([c in keep_classes for c in gt.class_name], dtype=bool)
        size_ok = np.all(np.isfinite(gt.boxes.size) & (gt.boxes.size > 0), axis=1) & np.all(
            np.isfinite(gt.boxes.center), axis=1
        )
        stats.dropped_unknown_class += int((~known).sum())
        stats.dropped_bad_size += int((known & ~size_ok).sum())
        labels = gt.select(known & size_ok)
        world = labels.boxes.transform(cf.vehicle.T_world_from_lidar, "world")
        track_id, renamed = _unique_track_ids(np.asarray(labels.track_id, dtype=object))
        stats.renamed_duplicate_track_ids += renamed
        by_sequence[cf.sequence_id].append(
            GroundTruthFrame(
                sample_token=token,
                sequence_id=cf.sequence_id,
                timestamp=float(cf.vehicle.timestamp),
                ego_translation=np.asarray(cf.vehicle.T_world_from_ego, dtype=np.float64)[:3, 3].copy(),
                boxes=world,
                class_name=np.asarray(labels.class_name, dtype=object),
                track_id=track_id,
                from_side=np.asarray(labels.from_side, dtype=object),
            )
        )
    out: dict[str, GroundTruthFrame] = {}
    for seq in sorted(by_sequence):
        seq_frames = sorted(by_sequence[seq], key=lambda f: (f.timestamp, f.sample_token))
        if estimate_velocity:
            seq_frames = _estimate_velocities(seq_frames)
        for f in seq_frames:
            out[f.sample_token] = f
    stats.frames = len(out)
    stats.boxes = sum(len(f) for f in out.values())
    return GroundTruth(out, protocol, stats)


def ground_truth_from_spd(
    root: str | Path, split: str = "val", protocol: EvalProtocol = SPD_NUSCENES_V1
) -> GroundTruth:
    """GT of split ``split`` of the V2X-Seq-SPD (or V2X-Sim 2.0) root ``root`` (poses and labels only, no
    point clouds)."""
    from letvic.data.formats import open_dataset

    dataset = open_dataset(root, split=split)
    return build_ground_truth((dataset.get(i, load_points=False) for i in range(len(dataset))), protocol)
