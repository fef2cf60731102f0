"""The schedule and clock on which the roadside and the vehicle replay a recorded root, each its own side.

Both programs open the same root (on two machines: a copy of it) at latency 0 and derive the same
:class:`ReplaySchedule` from it: the vehicle sequences of the split one after another, each lasting from
the earliest to the latest timestamp of its vehicle sweeps and their synchronous infrastructure sweeps,
with :data:`SEGMENT_GAP_S` between sequences; a sweep is due at ``at_s`` seconds after the start (at speed
1), i.e. at its own timestamp relative to its sequence's first. Sweeps keep their recorded timestamps
(the sensors' common clock), which are what the message carries and what the vehicle's age of a message
is computed from.

:class:`ReplayClock` maps schedule time to the wall clock: ``start_unix_s + at_s / speed``; two programs
given the same start (``--start-at``; synchronised clocks on two machines) replay in step.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from letvic.data.formats import CooperativeDataset
from letvic.data.structures import AgentRole

#: seconds of schedule between two sequences
SEGMENT_GAP_S = 1.0


@dataclass(frozen=True)
class ScheduledSweep:
    """One sweep of one side and when it is due.

    Attributes:
        role: vehicle or infrastructure.
        frame_id, sequence_id: the sweep's own ids (its side's sequence).
        segment: the vehicle sequence it is replayed with.
        timestamp: its capture time (s, the recording's clock).
        at_s: when it is due, seconds after the start at speed 1.
        system_error_offset: vehicle sweeps: the dataset's (dx, dy) correction of the infrastructure pose
            for this frame (0, 0 for infrastructure sweeps).
        index: the dataset position of the cooperative entry it comes from.
    """

    role: AgentRole
    frame_id: str
    sequence_id: str
    segment: str
    timestamp: float
    at_s: float
    system_error_offset: tuple[float, float] = (0.0, 0.0)
    index: int = -1


@dataclass(frozen=True)
class ReplaySchedule:
    """Both sides' sweeps in due order.

    Attributes:
        vehicle: the vehicle sweeps (every frame of the split, dataset order).
        infrastructure: the distinct synchronous infrastructure sweeps, by due time.
        paired: vehicle sequence id -> the infrastructure sequence ids paired with it (the vehicle uses
            messages of those only: two recorded sequences may share a time range).
        duration_s: the schedule's length at speed 1.
    """

    vehicle: tuple[ScheduledSweep, ...]
    infrastructure: tuple[ScheduledSweep, ...]
    paired: dict[str, frozenset[str]]
    duration_s: float

    @classmethod
    def of(cls, dataset: CooperativeDataset) -> ReplaySchedule:
        """The schedule of a dataset opened at latency 0 (its infrastructure frames are the synchronous ones)."""
        vehicle, infra, paired = [], {}, {}
        start = 0.0
        for seq_id, indices in dataset.sequences().items():
            frames = [dataset.get(i, load_points=False) for i in indices]
            times = [f.vehicle.timestamp for f in frames] + [f.infrastructure.timestamp for f in frames
                                                               if f.infrastructure is not None]
            base = min(times)
            for index, f in zip(indices, frames):
                vehicle.append(ScheduledSweep(AgentRole.VEHICLE, f.vehicle.frame_id, seq_id, seq_id,
                                              f.vehicle.timestamp, start + f.vehicle.timestamp - base,
                                              tuple(float(v) for v in f.system_error_offset), index))
                inf = f.infrastructure
                if inf is not None and inf.frame_id not in infra:
                    infra[inf.frame_id] = ScheduledSweep(AgentRole.INFRASTRUCTURE, inf.frame_id, inf.sequence_id,
                                                         seq_id, inf.timestamp, start + inf.timestamp - base,
                                                         index=index)
            paired[seq_id] = frozenset(f.infrastructure.sequence_id for f in frames if f.infrastructure is not None)
            start += max(times) - base + SEGMENT_GAP_S
        return cls(tuple(vehicle), tuple(sorted(infra.values(), key=lambda s: (s.at_s, s.frame_id))), paired,
                   max(0.0, start - SEGMENT_GAP_S))


@dataclass(frozen=True)
class ReplayClock:
    """Schedule time -> wall clock.

    Attributes:
        start_unix_s: wall-clock time (Unix seconds) of schedule time 0.
        speed: schedule seconds per wall second (2: twice as fast as recorded).
    """

    start_unix_s: float
    speed: float = 1.0

    def wall(self, at_s: float) -> float:
        """Unix time at which schedule time ``at_s`` is due."""
        return self.start_unix_s + at_s / self.speed

    def wait(self, at_s: float, stop: threading.Event | None = None) -> bool:
        """Sleep until ``at_s`` is due; False when ``stop`` was set meanwhile."""
        while True:
            left = self.wall(at_s) - time.time()
            if stop is not None and stop.is_set():
                return False
            if left <= 0:
                return True
            time.sleep(min(left, 0.05))


def open_replay(root: str, split: str) -> tuple[CooperativeDataset, ReplaySchedule]:
    """The root opened at latency 0 with ``split`` ("all": every sequence) and its schedule.

    Raises:
        ConfigError: the split has no frames. DataFormatError: see the readers.
    """
    from letvic.data.formats import open_dataset
    from letvic.errors import ConfigError

    dataset = open_dataset(root, split=None if split == "all" else split, latency_frames=0)
    if len(dataset) == 0:
        raise ConfigError(f"--data {root}: split {split!r} has no frames; nothing to replay")
    return dataset, ReplaySchedule.of(dataset)
