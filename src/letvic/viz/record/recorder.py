"""The recording API: a :class:`Recorder` takes one vehicle frame at a time and writes a Rerun or MCAP file.

The format follows the file name: ``.rrd`` (Rerun, ``rerun-sdk``) or ``.mcap`` (Foxglove, ``mcap``); both
libraries are the optional extra ``viz3d``. A vehicle loop (``letvic track``, a cooperative runtime's
vehicle process) records as it goes::

    with Recorder("run.rrd") as recorder:
        for frame in frames:                      # CooperativeFrame, in time order per sequence
            predictions = ...                     # FramePredictions (vehicle LiDAR or world frame) or None
            recorder.add_frame(frame, predictions, message_age_s=age, vehicle_only=not used_infrastructure)

The file is written to a temporary beside its destination and renamed into place by ``close()`` (the
``with`` block's end); an exception inside the block removes the temporary instead, so a failed run
never leaves a truncated recording under the destination name. :func:`record_run` records the frames
of a dataset with a finished run's predictions (``letvic record``, ``--record`` of track / baseline /
demo).
"""

from __future__ import annotations

import enum
import os
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from letvic.data.structures import CooperativeFrame
from letvic.errors import ConfigError
from letvic.eval.results import FramePredictions, SampleBoxes
from letvic.viz.record.content import RecordedFrame, TrackTrails, recorded_frame

#: how many seconds of each track's centres a trajectory shows
DEFAULT_TRAIL_SECONDS: float = 3.0


class RecordingFormat(enum.Enum):
    """A recording file format; the value is its file suffix."""

    RERUN = ".rrd"
    MCAP = ".mcap"

    @classmethod
    def of(cls, path: str | Path, flag: str = "recording") -> RecordingFormat:
        """The format of ``path`` by its suffix (case-insensitive); ``ConfigError`` naming ``flag`` otherwise."""
        suffix = Path(path).suffix.lower()
        for fmt in cls:
            if fmt.value == suffix:
                return fmt
        raise ConfigError(f"{flag} {path}: unknown recording format {suffix or '(no suffix)'!r}; expected a .rrd "
                          "(Rerun) or .mcap (Foxglove) file name")

    def check_installed(self) -> None:
        """Import the format's library; ``ConfigError`` naming the ``viz3d`` extra when it is missing."""
        if self is RecordingFormat.RERUN:
            from letvic.viz.record.rerun_file import import_rerun

            import_rerun()
        else:
            from letvic.viz.record.mcap_file import import_mcap_writer

            import_mcap_writer()


def check_recording_path(path: str | Path, flag: str, inputs: Sequence[str | Path] = ()) -> Path:
    """``path`` checked before any work: a known suffix, its library installed, a writable place
    (not a folder, not under a regular file, not one of ``inputs``). Raises ``ConfigError`` naming ``flag``."""
    from letvic.outputs import output_file

    fmt = RecordingFormat.of(path, flag)
    fmt.check_installed()
    return output_file(path, flag, inputs)


class Recorder:
    """A recording being written, one vehicle frame at a time (see the module docstring).

    Args:
        path: the ``.rrd`` or ``.mcap`` file to write (replaced when it exists).
        trail_seconds: how far back each track's trajectory reaches (s).

    Attributes:
        path, format: the destination and its format.
        frames: frames recorded so far.
        vehicle_only_frames: of them, frames that ran without infrastructure input.
    """

    def __init__(self, path: str | Path, trail_seconds: float = DEFAULT_TRAIL_SECONDS) -> None:
        self.path = Path(path)
        self.format = RecordingFormat.of(self.path)
        self.format.check_installed()
        self._trails = TrackTrails(trail_seconds)
        self.frames = 0
        self.vehicle_only_frames = 0
        self._sequence: str | None = None
        self._origin = np.zeros(3)
        self._last_time = -np.inf
        self._last_frame = ""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=self.format.value, dir=self.path.parent)
        os.close(fd)
        self._tmp = Path(tmp)
        try:
            if self.format is RecordingFormat.RERUN:
                from letvic.viz.record.rerun_file import RerunFile

                self._file = RerunFile(self._tmp)
            else:
                from letvic.viz.record.mcap_file import McapFile

                self._file = McapFile(self._tmp)
        except BaseException:
            self._tmp.unlink(missing_ok=True)
            raise
        self._open = True

    def add_frame(
        self,
        frame: CooperativeFrame,
        predictions: FramePredictions | SampleBoxes | None = None,
        *,
        message_age_s: float | None = None,
        vehicle_only: bool | None = None,
    ) -> RecordedFrame:
        """Record one vehicle frame.

        Args:
            frame: the cooperative frame (vehicle sweep and pose, GT, and the infrastructure sweep when the
                caller has one: a runtime that receives features passes ``infrastructure=None``).
            predictions: the run's boxes of this frame, in "vehicle_lidar" or "world" (None: no boxes).
            message_age_s: the measured age of the infrastructure message used (s); default: the frame's
                ``latency_s`` when it has an infrastructure sweep.
            vehicle_only: whether the model ran without infrastructure input; default: the frame has no
                infrastructure sweep.

        Returns:
            what was recorded (all in "vehicle_lidar", see :class:`RecordedFrame`).

        Raises:
            ValueError: the recorder is closed, or the frame is older than the previous frame of its sequence.
        """
        if not self._open:
            raise ValueError(f"{self.path}: the recording is closed")
        if frame.sequence_id != self._sequence:
            self._sequence = frame.sequence_id
            self._origin = np.array(frame.vehicle.T_world_from_lidar[:3, 3], dtype=np.float64)
            self._trails.reset()
            self._last_time = -np.inf
        elif frame.vehicle.timestamp < self._last_time:
            raise ValueError(f"frame {frame.frame_id} (t = {frame.vehicle.timestamp:.6f} s) is older than frame "
                             f"{self._last_frame} (t = {self._last_time:.6f} s) of sequence {frame.sequence_id}: "
                             "record a sequence in time order")
        recorded = recorded_frame(self.frames, frame, predictions, self._origin, self._trails, message_age_s,
                                  vehicle_only)
        self._file.write(recorded)
        self._last_time, self._last_frame = frame.vehicle.timestamp, frame.frame_id
        self.frames += 1
        self.vehicle_only_frames += recorded.vehicle_only
        return recorded

    def close(self) -> Path:
        """Finish the file and move it to ``path``; returns ``path``. Closing twice does nothing."""
        if self._open:
            self._open = False
            try:
                self._file.close()
            except BaseException:
                self._tmp.unlink(missing_ok=True)
                raise
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self._tmp, 0o666 & ~umask)  # mkstemp creates 0600
            os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Stop without writing ``path`` (the temporary is removed)."""
        if self._open:
            self._open = False
            try:
                self._file.close()
            finally:
                self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


@dataclass(frozen=True)
class RecordingSummary:
    """What :func:`record_run` wrote.

    Attributes:
        path: the recording.
        frames: vehicle frames recorded; sequences: how many sequences they belong to.
        vehicle_only_frames: frames that ran without infrastructure input.
        frames_without_predictions: frames the predictions had no entry for (recorded without boxes).
        predicted_boxes, gt_boxes: boxes recorded over all frames.
    """

    path: Path
    frames: int
    sequences: int
    vehicle_only_frames: int
    frames_without_predictions: int
    predicted_boxes: int
    gt_boxes: int


def record_run(
    dataset,
    predictions: Mapping[str, FramePredictions | SampleBoxes],
    path: str | Path,
    indices: Sequence[int] | None = None,
    vehicle_only: Callable[[CooperativeFrame], bool] | None = None,
    trail_seconds: float = DEFAULT_TRAIL_SECONDS,
    progress: bool = False,
) -> RecordingSummary:
    """Record frames of ``dataset`` with a run's predictions.

    Args:
        dataset: an opened dataset (``letvic.data.formats.open_dataset``).
        predictions: vehicle frame id -> that frame's boxes (a results file's samples, or a run's
            ``FramePredictions``).
        path: the ``.rrd`` / ``.mcap`` file.
        indices: dataset positions to record (default all); recorded sequence by sequence, sequences
            ordered by their first vehicle timestamp, frames in time order.
        vehicle_only: whether the model ran a frame without infrastructure input (a vehicle-only model
            such as LET-V: every frame); default: the frame has no infrastructure sweep.
        trail_seconds: trajectory length (s).
        progress: show a progress bar.
    """
    from tqdm import tqdm

    chosen = list(range(len(dataset))) if indices is None else [int(i) for i in indices]
    by_sequence: dict[str, list[int]] = {}
    wanted = set(chosen)
    for seq, idx in dataset.sequences().items():  # each sequence's positions are in time order
        picked = [i for i in idx if i in wanted]
        if picked:
            by_sequence[seq] = picked
    order = sorted(by_sequence, key=lambda s: dataset.get(by_sequence[s][0], load_points=False).vehicle.timestamp)
    missing = boxes = gt = 0
    bar = tqdm(total=len(chosen), desc="record", unit="frame", disable=not progress, dynamic_ncols=True)
    with Recorder(path, trail_seconds) as recorder:
        for seq in order:
            for i in by_sequence[seq]:
                frame = dataset[i]
                pred = predictions.get(frame.frame_id)
                missing += pred is None
                only = None if vehicle_only is None else bool(vehicle_only(frame))
                recorded = recorder.add_frame(frame, pred, vehicle_only=only)
                boxes += len(recorded.predictions)
                gt += len(recorded.gt)
                bar.update(1)
    bar.close()
    return RecordingSummary(recorder.path, recorder.frames, len(order), recorder.vehicle_only_frames, missing,
                            boxes, gt)
