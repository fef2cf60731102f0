"""Write recorded frames to a Rerun recording (``.rrd``) with ``rerun-sdk``; no viewer is started.

Entity paths (``world`` is the map frame, z up; ``world/ego`` is the vehicle LiDAR frame, placed by its
per-frame ``Transform3D``, so everything under it is logged in "vehicle_lidar" coordinates):

- ``world/ego``: ``Transform3D`` T_map_from_lidar, the ego pose.
- ``world/ego/points/vehicle``, ``world/ego/points/infrastructure``: ``Points3D`` (one colour per side;
  the infrastructure cloud is empty on frames without one).
- ``world/ego/gt``: ``Boxes3D``, the cooperative ground truth (labels "track id, class").
- ``world/ego/tracks``: ``Boxes3D``, the predictions (labels "track id, class, score", a stable colour per
  track id, class ids of :data:`~letvic.viz.record.content.CLASS_IDS`).
- ``world/ego/trajectories``: ``LineStrips3D``, each current track's recent centres.
- ``infrastructure/latency_s``, ``infrastructure/message_age_s``: ``Scalars`` (s), logged on frames that
  used infrastructure; ``infrastructure/vehicle_only``: ``Scalars`` 1 for a vehicle-only frame, else 0.

Timelines: ``vehicle_time`` (the vehicle sweep timestamps) and ``frame`` (the recording's frame index).
A default blueprint shows the 3-D view (its camera following ``world/ego``) and the infrastructure plots
side by side. Labels: drawn for the tracks, kept in the data but not drawn for the GT boxes and the
trajectories (they would cover the tracks' labels).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from letvic.errors import ConfigError
from letvic.viz.record import INSTALL_HINT
from letvic.viz.record.content import (CLASS_IDS, GT_RGB, INFRASTRUCTURE_RGB, OTHER_CLASS_ID, VEHICLE_RGB,
                                       RecordedBoxes, RecordedFrame, class_id, track_rgb)


APPLICATION_ID = "letvic"
TIMELINE = "vehicle_time"
FRAME_TIMELINE = "frame"


def import_rerun():
    """The ``rerun`` module; ``ConfigError`` naming the extra when rerun-sdk is not installed."""
    try:
        import rerun
    except ImportError as exc:
        raise ConfigError(f"a Rerun recording (.rrd) needs rerun-sdk, which is not installed ({exc}); install "
                          f"the extra: {INSTALL_HINT}") from None
    return rerun


class RerunFile:
    """A ``.rrd`` file being written, one :class:`RecordedFrame` at a time.

    Args:
        path: the file to write (created or replaced).
    """

    def __init__(self, path: str | Path) -> None:
        rr = import_rerun()
        import rerun.blueprint as rrb

        self._rr = rr
        self.path = Path(path)
        self._rec = rr.RecordingStream(APPLICATION_ID)
        self._rec.set_log_time_enabled(False)
        self._rec.set_log_tick_enabled(False)
        blueprint = rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="/world", name="vehicle and infrastructure (map frame)",
                                  # the camera follows the car from behind-left and above (metres, map frame)
                                  eye_controls=rrb.EyeControls3D(position=[-45.0, -35.0, 40.0],
                                                                 look_target=[0.0, 0.0, 0.0],
                                                                 tracking_entity="/world/ego")),
                rrb.TimeSeriesView(origin="/infrastructure", name="infrastructure message (s) / vehicle-only"),
                column_shares=[3, 1],
            ),
            collapse_panels=True,
        )
        self._rec.save(str(self.path), default_blueprint=blueprint)
        self._rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        classes = [(i, name) for name, i in CLASS_IDS.items()] + [(OTHER_CLASS_ID, "other")]
        self._rec.log("world", rr.AnnotationContext(classes), static=True)
        self._closed = False

    def _boxes(self, boxes: RecordedBoxes, fixed: tuple[int, int, int] | None, show_labels: bool):
        rr = self._rr
        b = boxes.boxes
        return rr.Boxes3D(
            centers=b.center.astype(np.float32).reshape(-1, 3),
            half_sizes=(b.size / 2).astype(np.float32).reshape(-1, 3),
            quaternions=boxes.quaternions_xyzw().astype(np.float32).reshape(-1, 4),
            colors=boxes.rgb(fixed),
            labels=boxes.labels(),
            class_ids=np.array([class_id(c) for c in boxes.class_name], dtype=np.uint16),
            show_labels=show_labels,
        )

    def write(self, frame: RecordedFrame) -> None:
        """Log one frame at its vehicle timestamp."""
        rr, rec = self._rr, self._rec
        # integer microseconds (SPD's unit): a float of seconds since 1970 would lose the last digits
        rec.set_time(TIMELINE, timestamp=np.datetime64(int(round(frame.timestamp * 1e6)), "us"))
        rec.set_time(FRAME_TIMELINE, sequence=int(frame.index))
        T = frame.T_map_from_lidar
        rec.log("world/ego", rr.Transform3D(translation=T[:3, 3].astype(np.float32),
                                            mat3x3=T[:3, :3].astype(np.float32)))
        rec.log("world/ego/points/vehicle",
                rr.Points3D(frame.vehicle_points[:, :3], colors=np.array(VEHICLE_RGB, dtype=np.uint8)))
        rec.log("world/ego/points/infrastructure",
                rr.Points3D(frame.infrastructure_points[:, :3], colors=np.array(INFRASTRUCTURE_RGB, dtype=np.uint8)))
        rec.log("world/ego/gt", self._boxes(frame.gt, GT_RGB, show_labels=False))  # labels kept in the data, not drawn
        rec.log("world/ego/tracks", self._boxes(frame.predictions, None, show_labels=True))
        ids = list(frame.trails)
        rec.log("world/ego/trajectories", rr.LineStrips3D(
            [frame.trails[t].astype(np.float32) for t in ids],
            colors=np.array([track_rgb(t) for t in ids], dtype=np.uint8).reshape(-1, 3),
            labels=ids,
            show_labels=False,
        ))
        if frame.latency_s is not None:
            rec.log("infrastructure/latency_s", rr.Scalars(float(frame.latency_s)))
        if frame.message_age_s is not None:
            rec.log("infrastructure/message_age_s", rr.Scalars(float(frame.message_age_s)))
        rec.log("infrastructure/vehicle_only", rr.Scalars(1.0 if frame.vehicle_only else 0.0))

    def close(self) -> None:
        """Flush and finish the file (its footer is written); further writes are errors."""
        if not self._closed:
            self._rec.disconnect()
            self._closed = True
