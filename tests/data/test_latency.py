"""Latency pairing conventions, including the start of a sequence and missing frames."""

from __future__ import annotations

import pytest

from letvic.data.latency import LatencyConvention, PairingStatus, frame_interval_s, frames_at_interval, pair_sequence

SYNC = ["000100", "000101", "000102", "000103"]
KNOWN = set(SYNC) | {"000098", "000099"}  # two earlier infrastructure frames exist on disk


def _ids(pairings):
    return [p.infrastructure_frame for p in pairings]


def test_zero_latency_is_the_synchronous_pairing():
    for conv in LatencyConvention:
        assert _ids(pair_sequence(SYNC, 0, conv, KNOWN)) == SYNC


def test_letvic_uses_the_entry_k_earlier_and_skips_the_start():
    out = pair_sequence(SYNC, 2, LatencyConvention.LETVIC, KNOWN)
    assert _ids(out) == [None, None, "000100", "000101"]
    assert [p.status for p in out[:2]] == [PairingStatus.BEFORE_START] * 2
    assert out[2].status is PairingStatus.OK


def test_letvic_follows_entries_not_frame_numbers():
    sync = ["000100", "000103", "000104"]  # the infrastructure skipped frames 101, 102
    assert _ids(pair_sequence(sync, 1, LatencyConvention.LETVIC, set(sync))) == [None, "000100", "000103"]


def test_dair_uses_frame_id_minus_k_within_the_valid_range():
    # valid range starts at 99: frame 100 - 1 = 99 is allowed, 100 - 2 = 98 is not
    out = pair_sequence(SYNC, 1, LatencyConvention.DAIR, KNOWN, valid_ranges=[(99, 103)])
    assert _ids(out) == ["000099", "000100", "000101", "000102"]
    out = pair_sequence(SYNC, 2, LatencyConvention.DAIR, KNOWN, valid_ranges=[(99, 103)])
    assert _ids(out) == [None, "000099", "000100", "000101"]
    assert out[0].status is PairingStatus.BEFORE_START


def test_dair_without_ranges_starts_at_the_first_synchronous_frame():
    out = pair_sequence(SYNC, 1, LatencyConvention.DAIR, KNOWN)
    assert _ids(out) == [None, "000100", "000101", "000102"]


def test_missing_frames():
    sync = ["000100", None, "000102", "000103"]
    known = {"000100", "000102", "000103"}
    out = pair_sequence(sync, 0, LatencyConvention.LETVIC, known)
    assert _ids(out) == ["000100", None, "000102", "000103"]
    assert out[1].status is PairingStatus.MISSING_FRAME
    # DAIR k=1: 102 - 1 = 101 is not on disk
    out = pair_sequence(["000100", "000102"], 1, LatencyConvention.DAIR, known)
    assert [p.status for p in out] == [PairingStatus.BEFORE_START, PairingStatus.MISSING_FRAME]
    # LET-VIC k=1 over an entry that names no frame
    out = pair_sequence(sync, 1, LatencyConvention.LETVIC, known)
    assert _ids(out) == [None, "000100", None, "000102"]


def frames_from_ms(latency_ms, vehicle_timestamps_s):
    """What the reader does per sequence."""
    return frames_at_interval(latency_ms, frame_interval_s(vehicle_timestamps_s))


def test_frames_from_ms_uses_the_median_interval():
    ts = [0.0, 0.1, 0.2, 0.3, 0.9]  # one long gap does not move the median
    assert frames_from_ms(200, ts) == 2
    assert frames_from_ms(0, ts) == 0
    assert frames_from_ms(140, ts) == 1
    assert frames_from_ms(300, [0.0, 0.05, 0.1]) == 6  # 20 Hz
    assert frames_from_ms(100, [5.0]) == 1  # single entry: 10 Hz assumed
    five_hz = [0.2 * i for i in range(10)]
    assert [frames_from_ms(ms, five_hz) for ms in (0, 100, 200, 300)] == [0, 1, 1, 2]  # ties: the longer delay
    assert frames_from_ms(149, ts) == 1 and frames_from_ms(151, ts) == 2
    with pytest.raises(ValueError):
        frames_from_ms(-1, ts)


def test_parse_and_bad_k():
    assert LatencyConvention.parse("DAIR") is LatencyConvention.DAIR
    with pytest.raises(ValueError, match="dair"):
        LatencyConvention.parse("v2x")
    with pytest.raises(ValueError):
        pair_sequence(SYNC, -1, LatencyConvention.DAIR, KNOWN)
