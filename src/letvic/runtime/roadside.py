"""The roadside program's loop: replay the infrastructure sweeps at their times, run the roadside half, sign, send.

For each infrastructure sweep of the :class:`~letvic.runtime.replay.ReplaySchedule`, in due order: its
point cloud is read ahead of time (the sensor delivers it at capture), the loop waits until the sweep is
due, runs :func:`~letvic.runtime.split.roadside_features`, encodes and signs the message
(:func:`~letvic.runtime.message.encode`) and hands it to ``send`` (the publisher, possibly through a
:class:`~letvic.runtime.faults.FaultyLink`). A sweep already more than ``max_lag_s`` overdue when its turn
comes (the unit was restarted mid-run, or cannot keep up) is skipped and counted, not sent late.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from letvic.data.formats import CooperativeDataset
from letvic.data.structures import AgentFrame
from letvic.errors import ConfigError
from letvic.models.letvic import LETVIC
from letvic.runtime.figures import RoadsideReport
from letvic.runtime.keys import SigningKey
from letvic.runtime.message import ID_BYTES, FeatureDtype, SequenceCounter, encode, model_id
from letvic.runtime.replay import ReplayClock, ReplaySchedule, ScheduledSweep
from letvic.runtime.split import roadside_features

#: default lag bound (s of wall clock) beyond which a sweep is skipped
DEFAULT_MAX_LAG_S = 0.5


def run_roadside(model: LETVIC, dataset: CooperativeDataset, schedule: ReplaySchedule, key: SigningKey,
                 send: Callable[[bytes], None], clock: ReplayClock, dtype: FeatureDtype = FeatureDtype.FLOAT16,
                 max_lag_s: float = DEFAULT_MAX_LAG_S, stop: threading.Event | None = None,
                 on_sent: Callable[[RoadsideReport], None] | None = None) -> RoadsideReport:
    """Replay the schedule's infrastructure sweeps (see the module docstring); returns what was done.

    Args:
        model: the checkpoint's model (its roadside half runs; eval mode).
        dataset: the root opened at latency 0 (``schedule`` was made from it).
        schedule: what to send when.
        key: signs every message.
        send: publishes one message.
        clock: maps the schedule to the wall clock.
        dtype: the payload's number type.
        max_lag_s: sweeps more overdue than this are skipped.
        stop: set it to end the loop early.
        on_sent: called after each sent message (status printing).

    Raises:
        ConfigError: a sweep's ids do not fit in a message.
    """
    too_long = next((s for s in schedule.infrastructure if max(len(s.frame_id), len(s.sequence_id)) > ID_BYTES), None)
    if too_long is not None:
        raise ConfigError(f"infrastructure frame {too_long.frame_id!r} of sequence {too_long.sequence_id!r}: a "
                          f"message carries ids of at most {ID_BYTES} characters")
    model.eval()
    report = RoadsideReport(sweeps=len(schedule.infrastructure))
    counter, model_digest = SequenceCounter(), model_id(model)
    t_start = time.time()
    sweeps = list(schedule.infrastructure)
    preloaded: dict[int, AgentFrame | None] = {}

    def overdue(sweep: ScheduledSweep) -> bool:
        return time.time() - clock.wall(sweep.at_s) > max_lag_s

    for i, sweep in enumerate(sweeps):
        if stop is not None and stop.is_set():
            break
        if overdue(sweep):
            report.late_skipped += 1
            continue
        frame = preloaded.pop(i) if i in preloaded else dataset.infrastructure_frame(sweep.frame_id)
        if not clock.wait(sweep.at_s, stop):
            break
        if overdue(sweep):
            report.late_skipped += 1
            continue
        if frame is None:
            report.missing += 1
            continue
        t0 = time.perf_counter()
        features = roadside_features(model, frame)
        try:
            data = encode(features, key, counter.next(), model_digest, dtype, codec=model.message)
        except ValueError:  # a NaN in the maps
            report.unsendable += 1
            continue
        report.compute_ms.append(1000.0 * (time.perf_counter() - t0))
        send(data)
        report.sent += 1
        report.bytes_sent += len(data)
        if on_sent is not None:
            on_sent(report)
        if i + 1 < len(sweeps):  # read the next sweep while waiting for it (a sensor delivers it at capture)
            preloaded[i + 1] = dataset.infrastructure_frame(sweeps[i + 1].frame_id)
    report.seconds = time.time() - t_start
    return report
