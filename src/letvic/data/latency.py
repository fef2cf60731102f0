"""Latency pairing: which infrastructure frame the car has at vehicle time, for a delay of k frames.

Two conventions exist (REFERENCE section 4); both keep the ground truth at vehicle time:

- ``DAIR`` (DAIR-V2X toolkit): take the synchronous infrastructure frame id f of the cooperative
  entry and use frame id ``f - k`` of the infrastructure side. If ``f - k`` is before the start of
  the infrastructure sequence's valid range that contains f (``valid_frames_splits``), the pair has
  no infrastructure frame (skipped, counted); if frame ``f - k`` is simply absent, likewise.
- ``LETVIC`` (the LET-VIC release): use the infrastructure frame of the cooperative entry k entries
  earlier in the same sequence (entries ordered by vehicle time). For the first k entries of a
  sequence there is no earlier entry: the pair has no infrastructure frame (skipped, counted) - the
  car has not received a message yet. (Clamping to the first entry would silently use a smaller
  delay than requested.)

A delay in milliseconds is turned into frames per sequence with the sequence's median vehicle frame
interval (0.1 s when a sequence has one entry): the nearest whole frame, a half-frame tie taking the
longer delay - at 5 Hz, 100 ms is 1 frame (200 ms) and 300 ms 2 frames (400 ms), whatever the float
noise of the timestamps. The reader warns (``SPDDataset.stats.latency_rounded``) where the delay
applied is not the one requested. The latency actually applied, ``t_v - t_i``, is computed from the
timestamps by the reader.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Frame interval assumed for a sequence with a single cooperative entry (10 Hz).
DEFAULT_FRAME_INTERVAL_S = 0.1


class LatencyConvention(enum.Enum):
    """How a delay of k frames picks the infrastructure frame (see the module docstring)."""

    DAIR = "dair"
    LETVIC = "letvic"

    @classmethod
    def parse(cls, name: str) -> LatencyConvention:
        """The convention named ``name`` ("dair" / "letvic", case-insensitive)."""
        try:
            return cls(name.lower())
        except ValueError:
            raise ValueError(f"unknown latency convention {name!r}; expected one of "
                             f"{[c.value for c in cls]}") from None


class PairingStatus(enum.Enum):
    """Outcome of pairing one cooperative entry."""

    OK = "ok"
    BEFORE_START = "before_start"  # the delayed frame would precede the sequence's (valid) start
    MISSING_FRAME = "missing_frame"  # the infrastructure frame is not in the infrastructure data_info


@dataclass(frozen=True)
class Pairing:
    """The infrastructure frame chosen for one cooperative entry.

    Attributes:
        infrastructure_frame: the frame id to use, or None.
        status: why it is None (``OK`` when a frame was chosen).
    """

    infrastructure_frame: str | None
    status: PairingStatus


def frame_interval_s(vehicle_timestamps_s: Sequence[float]) -> float:
    """Median positive interval of a sequence's vehicle timestamps (seconds; 0.1 with fewer than two)."""
    steps = np.diff(np.sort(np.asarray(vehicle_timestamps_s, dtype=np.float64)))
    steps = steps[steps > 0]
    return float(np.median(steps)) if steps.size else DEFAULT_FRAME_INTERVAL_S


def frames_at_interval(latency_ms: float, interval_s: float) -> int:
    """Delay in frames for ``latency_ms`` at frames ``interval_s`` seconds apart: the nearest whole
    frame, a half-frame tie taking the longer delay (tolerant of float noise: 300 ms at 0.2 s is 2).

    Raises:
        ValueError: negative delay.
    """
    if latency_ms < 0:
        raise ValueError(f"latency must be >= 0 ms, got {latency_ms}")
    return int(np.floor(latency_ms / 1000.0 / interval_s + 0.5 + 1e-6))


def _range_start(frame_num: int, valid_ranges: Sequence[tuple[int, int]]) -> int | None:
    for start, end in valid_ranges:
        if start <= frame_num <= end:
            return start
    return None


def pair_sequence(
    synchronous_frames: Sequence[str | None],
    k: int,
    convention: LatencyConvention,
    known_frames: set[str] | dict,
    valid_ranges: Sequence[tuple[int, int]] = (),
) -> list[Pairing]:
    """Choose the infrastructure frame of each cooperative entry of one sequence.

    Args:
        synchronous_frames: per cooperative entry, in vehicle-time order, the infrastructure frame id
            of that entry (latency 0) or None when the entry names none.
        k: delay in frames (>= 0).
        convention: DAIR or LETVIC.
        known_frames: infrastructure frame ids present in the infrastructure data_info.
        valid_ranges: DAIR only: the infrastructure sequence's valid (start, end) frame-number ranges
            (inclusive); when empty or when no range contains f, the range starts at the smallest
            known frame number of the synchronous frames of this sequence.

    Returns:
        One :class:`Pairing` per entry.
    """
    if k < 0:
        raise ValueError(f"latency must be >= 0 frames, got {k}")
    out: list[Pairing] = []
    if convention is LatencyConvention.LETVIC:
        for j in range(len(synchronous_frames)):
            if j - k < 0:
                out.append(Pairing(None, PairingStatus.BEFORE_START))
                continue
            fid = synchronous_frames[j - k]
            ok = fid is not None and fid in known_frames
            out.append(Pairing(fid if ok else None, PairingStatus.OK if ok else PairingStatus.MISSING_FRAME))
        return out

    nums = [int(f) for f in synchronous_frames if f is not None and f in known_frames]
    fallback_start = min(nums) if nums else None
    for fid in synchronous_frames:
        if fid is None:
            out.append(Pairing(None, PairingStatus.MISSING_FRAME))
            continue
        num = int(fid)
        start = _range_start(num, valid_ranges)
        if start is None:
            start = fallback_start if fallback_start is not None else num
        target = num - k
        if target < start:
            out.append(Pairing(None, PairingStatus.BEFORE_START))
            continue
        target_id = f"{target:0{len(fid)}d}"
        if target_id not in known_frames:
            out.append(Pairing(None, PairingStatus.MISSING_FRAME))
        else:
            out.append(Pairing(target_id, PairingStatus.OK))
    return out
