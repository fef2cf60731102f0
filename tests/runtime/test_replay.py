"""The replay schedule both programs derive from a root, and its clock."""

import time

import pytest

from letvic.data.structures import AgentRole
from letvic.errors import ConfigError
from letvic.runtime.replay import SEGMENT_GAP_S, ReplayClock, open_replay


def test_the_schedule_replays_sequences_one_after_another(stream_root):
    _, schedule = open_replay(str(stream_root), "val")
    assert len(schedule.vehicle) == len(schedule.infrastructure) == 40
    assert schedule.paired == {"0001": frozenset({"0051"}), "0002": frozenset({"0052"})}
    v, i = schedule.vehicle, schedule.infrastructure
    assert all(s.role is AgentRole.VEHICLE for s in v) and all(s.role is AgentRole.INFRASTRUCTURE for s in i)
    assert i[0].at_s == 0.0 and v[0].at_s == pytest.approx(0.03, abs=1e-5)  # infrastructure 30 ms earlier
    assert v[1].at_s - v[0].at_s == pytest.approx(0.1, abs=1e-5)
    assert v[20].at_s == pytest.approx(1.93 + SEGMENT_GAP_S + 0.03, abs=1e-5)  # the second sequence after the gap
    assert [s.at_s for s in i] == sorted(s.at_s for s in i)
    assert v[0].system_error_offset == (0.1, -0.2) and v[5].index == 5
    assert schedule.duration_s == pytest.approx(2 * 1.93 + SEGMENT_GAP_S, abs=1e-5)


def test_an_empty_split_is_refused(stream_root):
    with pytest.raises(ConfigError, match="no frames"):
        open_replay(str(stream_root), "test")


def test_the_clock_scales_and_stops():
    clock = ReplayClock(start_unix_s=100.0, speed=2.0)
    assert clock.wall(3.0) == 101.5
    now = ReplayClock(time.time(), 1.0)
    t0 = time.monotonic()
    assert now.wait(0.1) and time.monotonic() - t0 >= 0.09
    import threading

    stop = threading.Event()
    stop.set()
    assert not now.wait(60.0, stop)
