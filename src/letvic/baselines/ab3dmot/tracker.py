"""AB3DMOT (Weng et al. 2020): tracking-by-detection with one Kalman filter per object.

Each call of :meth:`AB3DMOT.step` processes one frame, class by class (objects of different classes
are never associated), in the order of the released code:

1. predict every track one frame ahead (constant velocity, :mod:`.kalman`);
2. associate this frame's detections with the predicted boxes (:mod:`.association`: 3-D GIoU or
   centre distance, Hungarian or greedy, with a per-class threshold);
3. update matched tracks with their detection (after the orientation correction);
4. birth: start a track, with a new id, for every unmatched detection;
5. report the tracks updated in this frame that have been matched at least ``min_hits`` times in
   total (the birth counts as one), and delete the tracks unmatched for ``max_age`` frames in a row.

Frames: with ``TrackingFrame.SENSOR`` (the released DAIR-V2X behaviour) the tracker works in the
detections' own frame (the vehicle LiDAR), without ego-motion compensation, so a static object seen
from a moving car appears to move. With ``TrackingFrame.WORLD`` every frame's detections are moved
into the world frame with that frame's ``T_world_from_<sensor>`` first, so the filter sees true
object motion; the reported boxes are then in "world" (use :meth:`TrackedObjects.transform` to go
back to the sensor).

The filter's velocity is in metres per frame; reported velocities are divided by
``AB3DMOTConfig.frame_interval_s`` to give m/s.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from letvic.baselines.ab3dmot.association import AffinityMetric, Matcher, affinity, associate
from letvic.baselines.ab3dmot.kalman import BoxKalmanFilter, KalmanNoise
from letvic.data.objects import Detections, TrackedObjects
from letvic.errors import ConfigError
from letvic.geometry.boxes import Boxes3D


class TrackingFrame(enum.Enum):
    """Which frame the filters live in."""

    #: the detections' own frame, no ego-motion compensation (released DAIR-V2X behaviour)
    SENSOR = "sensor"
    #: the world frame: detections are moved there with the per-frame sensor pose
    WORLD = "world"


@dataclass(frozen=True)
class ClassTrackingParams:
    """Association and life-cycle parameters of one class.

    Attributes:
        matcher: Hungarian or greedy matching.
        metric: the affinity (3-D GIoU, or minus the centre distance in metres).
        threshold: smallest affinity a match may have (GIoU -0.2; for ``DIST_3D`` -2.0 means 2 m).
        min_hits: a track is reported once it has been matched this many times (birth included).
        max_age: a track is deleted after this many consecutive frames without a match.
    """

    matcher: Matcher = Matcher.HUNGARIAN
    metric: AffinityMetric = AffinityMetric.GIOU_3D
    threshold: float = -0.2
    min_hits: int = 3
    max_age: int = 2

    def __post_init__(self) -> None:
        if not isinstance(self.matcher, Matcher):
            raise ConfigError(
                f"ClassTrackingParams.matcher must be one of {[m.value for m in Matcher]}, got {self.matcher!r}"
            )
        if not isinstance(self.metric, AffinityMetric):
            raise ConfigError(
                f"ClassTrackingParams.metric must be one of {[m.value for m in AffinityMetric]}, got {self.metric!r}"
            )
        if self.min_hits < 1:
            raise ConfigError(f"ClassTrackingParams.min_hits must be >= 1, got {self.min_hits}")
        if self.max_age < 1:
            raise ConfigError(f"ClassTrackingParams.max_age must be >= 1, got {self.max_age}")
        if self.metric is AffinityMetric.GIOU_3D and not -1.0 <= self.threshold <= 1.0:
            raise ConfigError(f"ClassTrackingParams.threshold for giou_3d must be in [-1, 1], got {self.threshold}")
        if self.metric is AffinityMetric.DIST_3D and self.threshold > 0:
            raise ConfigError(
                f"ClassTrackingParams.threshold for dist_3d is minus a distance (<= 0), got {self.threshold}"
            )


def v2x_seq_class_params() -> dict[str, ClassTrackingParams]:
    """Per-class defaults: the values DAIR-V2X's AB3DMOT plugin uses for V2X-Seq.

    DAIR-V2X runs its detections (not PointRCNN / PV-RCNN) through the default branch of AB3DMOT's
    KITTI parameters: Car - Hungarian, GIoU >= -0.2, min_hits 3, max_age 2 (the only class it
    evaluates on V2X-Seq); Pedestrian - greedy, GIoU >= -0.4, 1, 4; Cyclist - Hungarian, centre
    distance <= 2 m, 3, 4. LET-VIC's ``bicycle`` takes the Cyclist values; ``traffic_cone`` (detection
    only in the paper's protocol) takes the Car values.
    """
    car = ClassTrackingParams(Matcher.HUNGARIAN, AffinityMetric.GIOU_3D, -0.2, min_hits=3, max_age=2)
    return {
        "car": car,
        "pedestrian": ClassTrackingParams(Matcher.GREEDY, AffinityMetric.GIOU_3D, -0.4, min_hits=1, max_age=4),
        "bicycle": ClassTrackingParams(Matcher.HUNGARIAN, AffinityMetric.DIST_3D, -2.0, min_hits=3, max_age=4),
        "traffic_cone": car,
    }


@dataclass(frozen=True)
class AB3DMOTConfig:
    """Configuration of :class:`AB3DMOT`.

    Attributes:
        class_params: class name -> its parameters; detections of a class not listed raise ConfigError.
        tracking_frame: SENSOR (released behaviour) or WORLD (ego motion removed).
        frame_interval_s: time between frames in seconds (0.1 at 10 Hz); converts m/frame to m/s.
        min_score: detections scoring below this are ignored (DAIR-V2X keeps all: 0).
        noise: the Kalman filter's noise model.
    """

    class_params: dict[str, ClassTrackingParams] = field(default_factory=v2x_seq_class_params)
    tracking_frame: TrackingFrame = TrackingFrame.SENSOR
    frame_interval_s: float = 0.1
    min_score: float = 0.0
    noise: KalmanNoise = field(default_factory=KalmanNoise)

    def __post_init__(self) -> None:
        if not isinstance(self.tracking_frame, TrackingFrame):
            raise ConfigError(
                f"AB3DMOTConfig.tracking_frame must be one of {[f.value for f in TrackingFrame]}, "
                f"got {self.tracking_frame!r}"
            )
        if not self.frame_interval_s > 0:
            raise ConfigError(f"AB3DMOTConfig.frame_interval_s must be > 0 seconds, got {self.frame_interval_s}")
        if not self.class_params:
            raise ConfigError("AB3DMOTConfig.class_params is empty; expected at least one class")

    def params_of(self, class_name: str) -> ClassTrackingParams:
        try:
            return self.class_params[class_name]
        except KeyError:
            raise ConfigError(
                f"AB3DMOTConfig.class_params has no entry for class {class_name!r}; "
                f"expected one of {sorted(self.class_params)}"
            ) from None


@dataclass
class Track:
    """The state of one tracked object.

    Attributes:
        track_id: identity, unique within a tracker run (starting at 1).
        class_name: the class it was born with (never changes).
        filter: its Kalman filter (box and velocity in the tracking frame).
        score: score of the detection it was last updated with.
        hits: number of detections matched so far, birth included.
        time_since_update: frames since the last match (0 right after a match).
        age: frames since birth.
    """

    track_id: int
    class_name: str
    filter: BoxKalmanFilter
    score: float
    hits: int = 1
    time_since_update: int = 0
    age: int = 0


def _measurements(boxes: Boxes3D) -> np.ndarray:
    """(N, 7) ``x, y, z, yaw, l, w, h`` of boxes."""
    return np.concatenate([boxes.center, boxes.yaw[:, None], boxes.size], axis=1)


def _boxes_of(tracks: Sequence[Track], frame: str, frame_interval_s: float) -> Boxes3D:
    if not tracks:
        return Boxes3D.empty(frame)
    b = np.stack([t.filter.box for t in tracks])
    v = np.stack([t.filter.velocity[:2] for t in tracks]) / frame_interval_s
    return Boxes3D(b[:, :3], b[:, 4:7], b[:, 3], v, frame)


class AB3DMOT:
    """The AB3DMOT tracker; call :meth:`step` once per frame, in time order, even with no detections.

    Args:
        config: parameters (defaults: DAIR-V2X's for V2X-Seq, sensor-frame tracking).
    """

    def __init__(self, config: AB3DMOTConfig | None = None) -> None:
        self.config = config or AB3DMOTConfig()
        self.reset()

    def reset(self) -> None:
        """Forget all tracks; the next id is 1 again."""
        self._tracks: list[Track] = []
        self._next_id = 1
        self._frame: str | None = None
        self.frame_count = 0

    @property
    def tracks(self) -> tuple[Track, ...]:
        """All live tracks (reported or not), in birth order."""
        return tuple(self._tracks)

    @property
    def num_tracks_started(self) -> int:
        """How many tracks were born since the last reset (reported or not)."""
        return self._next_id - 1

    def _to_tracking_frame(self, detections: Detections, T_world_from_sensor: np.ndarray | None) -> Detections:
        world = self.config.tracking_frame is TrackingFrame.WORLD
        if len(detections) == 0:  # nothing to move: any frame name and no pose will do (and none is fixed)
            return Detections.empty("world" if world else (self._frame or detections.boxes.frame))
        if world and detections.boxes.frame != "world":
            if T_world_from_sensor is None:
                raise ValueError(
                    f"world-frame tracking needs T_world_from_sensor for detections in {detections.boxes.frame!r}"
                )
            T = np.asarray(T_world_from_sensor, dtype=np.float64)
            if T.shape != (4, 4) or not np.isfinite(T).all():
                raise ValueError(f"T_world_from_sensor must be a finite (4, 4) transform, got shape {T.shape}")
            detections = detections.transform(T, "world")
        frame = detections.boxes.frame
        if self._frame is not None and frame != self._frame:
            raise ValueError(
                f"detections are in frame {frame!r} but the tracks are in {self._frame!r}; "
                "use TrackingFrame.WORLD to track across changing sensor frames"
            )
        self._frame = frame
        return detections

    def step(self, detections: Detections, T_world_from_sensor: np.ndarray | None = None) -> TrackedObjects:
        """Track one frame.

        Args:
            detections: this frame's detections (any frame; all frames of a run in the same one for
                SENSOR tracking; an empty set may name any frame).
            T_world_from_sensor: (4, 4) pose of the detections' frame in the world at this frame;
                required for WORLD tracking (unless the detections are already in "world" or there
                are none), ignored for SENSOR tracking.

        Returns:
            the confirmed tracks of this frame, sorted by track id, in the tracking frame.
        """
        cfg = self.config
        detections = self._to_tracking_frame(detections, T_world_from_sensor)
        detections = detections.select(detections.scores >= cfg.min_score)
        frame = detections.boxes.frame  # the tracking frame (the tracks' frame whenever there are tracks)
        for name in set(detections.class_names.tolist()):
            cfg.params_of(name)  # fail early on an unknown class
        self.frame_count += 1

        # 1. predict
        for trk in self._tracks:
            trk.filter.predict()
            trk.age += 1
            trk.time_since_update += 1

        # 2.-4. associate, update, birth - class by class
        measurements = _measurements(detections.boxes)
        born: list[Track] = []
        for name in sorted(set(detections.class_names.tolist()) | {t.class_name for t in self._tracks}):
            params = cfg.params_of(name)
            det_idx = np.flatnonzero(detections.class_names == name)
            trks = [t for t in self._tracks if t.class_name == name]
            predicted = _boxes_of(trks, frame, cfg.frame_interval_s)
            aff = affinity(detections.boxes.select(det_idx), predicted, params.metric)
            result = associate(aff, params.threshold, params.matcher)
            for d, t in result.matches:
                trk = trks[t]
                trk.filter.update(measurements[det_idx[d]])
                trk.score = float(detections.scores[det_idx[d]])
                trk.hits += 1
                trk.time_since_update = 0
            for d in result.unmatched_detections:
                i = det_idx[d]
                born.append(
                    Track(self._next_id, name, BoxKalmanFilter(measurements[i], cfg.noise), float(detections.scores[i]))
                )
                self._next_id += 1
        self._tracks.extend(born)

        # 5. report and delete
        reported = [
            t for t in self._tracks if t.time_since_update == 0 and t.hits >= cfg.params_of(t.class_name).min_hits
        ]
        self._tracks = [t for t in self._tracks if t.time_since_update < cfg.params_of(t.class_name).max_age]
        reported.sort(key=lambda t: t.track_id)
        return TrackedObjects(
            _boxes_of(reported, frame, cfg.frame_interval_s),
            np.array([t.class_name for t in reported], dtype=object),
            np.array([t.score for t in reported]),
            np.array([t.track_id for t in reported], dtype=np.int64),
        )


def track_sequence(
    frames: Sequence[Detections],
    T_world_from_sensor: Sequence[np.ndarray] | None = None,
    config: AB3DMOTConfig | None = None,
) -> list[TrackedObjects]:
    """Run a fresh :class:`AB3DMOT` over one sequence.

    Args:
        frames: the detections of each frame, in time order.
        T_world_from_sensor: one (4, 4) sensor pose per frame (needed for WORLD tracking).
        config: tracker parameters.

    Returns:
        the tracks reported at each frame (same length as ``frames``).
    """
    if T_world_from_sensor is not None and len(T_world_from_sensor) != len(frames):
        raise ValueError(f"got {len(frames)} frames but {len(T_world_from_sensor)} poses")
    tracker = AB3DMOT(config)
    poses = T_world_from_sensor if T_world_from_sensor is not None else [None] * len(frames)
    return [tracker.step(dets, T) for dets, T in zip(frames, poses)]
