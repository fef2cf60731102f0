"""The vehicle program's loop: replay the vehicle sweeps, take the newest accepted message, track every frame.

For each vehicle sweep of the :class:`~letvic.runtime.replay.ReplaySchedule` (its point cloud read ahead):

1. wait until the sweep is due (a vehicle slower than the sweeps processes each as soon as it can: no frame
   is skipped);
2. drain the :class:`~letvic.runtime.transport.Inbox` through the :class:`~letvic.runtime.guard.MessageGuard`
   (every refusal counted by reason) into a buffer of accepted messages (those no later frame can use are
   forgotten: older than the age bound at a frame of their sequence; at most :data:`BUFFER`, so that a
   vehicle running seconds behind its sweeps still finds the messages of the frames it is at);
3. pick the newest accepted message of an infrastructure sequence paired with this frame's sequence whose
   capture time is at most :data:`FUTURE_TOLERANCE_S` after the sweep's and whose age (sweep capture
   time minus message capture time) is at most ``max_age_s``; the same message serves later frames while
   no newer one arrives (its age growing);
4. run the vehicle half (:class:`~letvic.runtime.tracker.VehicleTracker`) with that message's features and
   its age as the time offset, or vehicle-only when none qualifies; record the frame's results entries and
   figures (:class:`~letvic.runtime.figures.VehicleReport`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from letvic.data.formats import CooperativeDataset
from letvic.eval.results import FramePredictions
from letvic.runtime.figures import VehicleReport
from letvic.runtime.guard import MessageGuard
from letvic.runtime.message import Message, Rejection
from letvic.runtime.replay import ReplayClock, ReplaySchedule, ScheduledSweep
from letvic.runtime.tracker import VehicleTracker
from letvic.runtime.transport import Inbox

#: a message captured up to this much after the vehicle sweep (s) may be fused: timestamp rounding only. A later
#: infrastructure sweep cannot have reached a car at its own capture time, so a vehicle that runs behind its
#: sweeps does not fuse one (with a negative offset, outside what the model was trained on)
FUTURE_TOLERANCE_S = 0.001
#: default bound on a fused message's age (s)
DEFAULT_MAX_AGE_S = 1.0
#: accepted messages kept for selection at most (letvic_small: 0.7 MB each); fewer when they age out
BUFFER = 128


class VehicleLoop:
    """The loop of the module docstring; :meth:`run` returns the report, :attr:`tracking` / :attr:`detection`
    hold the results entries of every frame and :attr:`ages_s` the age of the message each fused (None:
    vehicle-only).

    Args:
        tracker: the vehicle half.
        dataset: the root opened at latency 0 (``schedule`` was made from it).
        schedule: the frames and when they are due.
        guard: what is accepted.
        inbox: where the subscriber puts what arrives.
        clock: maps the schedule to the wall clock.
        max_age_s: messages older than this at use are not fused.
        on_frame: called after each frame with the report (the status line).
    """

    def __init__(self, tracker: VehicleTracker, dataset: CooperativeDataset, schedule: ReplaySchedule,
                 guard: MessageGuard, inbox: Inbox, clock: ReplayClock, max_age_s: float = DEFAULT_MAX_AGE_S,
                 on_frame: Callable[[VehicleReport], None] | None = None) -> None:
        self.tracker, self.dataset, self.schedule = tracker, dataset, schedule
        self.guard, self.inbox, self.clock, self.max_age_s = guard, inbox, clock, max_age_s
        self.on_frame = on_frame
        self.report = VehicleReport(expected_frames=len(schedule.vehicle))
        self.tracking: list[FramePredictions] = []
        self.detection: list[FramePredictions] = []
        self.ages_s: list[float | None] = []
        self.buffer: list[Message] = []
        self._newest_capture = -float("inf")
        self._arrivals = (2**63, 0)  # first and last arrival (ns) of an accepted message

    def _drain(self) -> None:
        for _ in range(self.inbox.take_oversized()):
            self.guard.reject(Rejection.OVERSIZED, "refused by the subscriber before copying")
        for received_ns, data in self.inbox.drain():
            message = self.guard.admit(data, received_ns)
            if message is not None:
                self.report.transport_ms.append((received_ns - message.header.sent_ns) / 1e6)
                self._arrivals = (min(self._arrivals[0], received_ns), max(self._arrivals[1], received_ns))
                self.report.out_of_order += message.header.capture_time_s < self._newest_capture
                self._newest_capture = max(self._newest_capture, message.header.capture_time_s)
                self.buffer.append(message)
        self.buffer.sort(key=lambda m: m.header.capture_time_s)
        del self.buffer[:-BUFFER]
        r = self.report
        r.received, r.accepted, r.bytes_received = self.guard.received, self.guard.accepted, self.inbox.bytes
        r.receive_seconds = max(0.0, (self._arrivals[1] - self._arrivals[0]) / 1e9)
        r.rejected = {k.value: v for k, v in self.guard.rejected.items()} | {"overflow": self.inbox.overflowed}

    def _prune(self, sweep: ScheduledSweep) -> None:
        """Forget the messages no later frame can use: those of this frame's paired sequences older than the
        age bound (frames of a sequence come in time order). Messages of other sequences wait for theirs."""
        paired = self.schedule.paired.get(sweep.sequence_id, frozenset())
        self.buffer = [m for m in self.buffer if not (m.header.sequence_id in paired
                                                      and sweep.timestamp - m.header.capture_time_s > self.max_age_s)]

    def select(self, sweep: ScheduledSweep) -> Message | None:
        """The newest buffered message usable at ``sweep`` (step 3 of the module docstring), or None."""
        paired = self.schedule.paired.get(sweep.sequence_id, frozenset())
        for message in reversed(self.buffer):
            h = message.header
            age = sweep.timestamp - h.capture_time_s
            if h.sequence_id in paired and -FUTURE_TOLERANCE_S <= age <= self.max_age_s:
                return message
        return None

    def run(self, stop: threading.Event | None = None) -> VehicleReport:
        """Track every vehicle frame of the schedule (``stop`` ends it early)."""
        r = self.report
        t_start = time.time()
        sweeps = list(self.schedule.vehicle)
        upcoming = self.dataset.vehicle_frame(sweeps[0].frame_id) if sweeps else None
        for i, sweep in enumerate(sweeps):
            vehicle = upcoming
            if not self.clock.wait(sweep.at_s, stop):
                break
            self._drain()
            message = self.select(sweep)
            features = None if message is None else message.features(
                self.tracker.model.device, self.tracker.model.message)
            frame = self.tracker.step(vehicle, features, sweep.system_error_offset)
            self.tracking.append(frame.tracking)
            self.detection.append(frame.detection)
            r.frames += 1
            r.step_ms.append(1000.0 * frame.seconds)
            r.end_to_end_ms.append(1000.0 * (time.time() - self.clock.wall(sweep.at_s)))
            if frame.fused:
                r.fused_frames += 1
                self.ages_s.append(sweep.timestamp - message.header.capture_time_s)
                r.age_ms.append(1000.0 * self.ages_s[-1])
            else:
                r.vehicle_only_frames += 1
                self.ages_s.append(None)
            r.seconds = time.time() - t_start
            self._prune(sweep)
            if self.on_frame is not None:
                self.on_frame(r)
            upcoming = self.dataset.vehicle_frame(sweeps[i + 1].frame_id) if i + 1 < len(sweeps) else None
        self._drain()
        r.seconds = time.time() - t_start
        return r
