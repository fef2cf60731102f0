"""What the two programs measure and print: per-frame figures, percentiles, counters, the status line.

Times (milliseconds):

- ``age``: a fused message's age at use, the vehicle sweep's capture time minus the infrastructure
  sweep's (both from the recording's clock; what the model receives as its time offset);
- ``end_to_end``: from a vehicle sweep being due (its capture, on the replay clock) to its tracks being
  ready, on the vehicle's wall clock (waiting for an earlier frame included);
- ``transport``: from the roadside signing a message to the vehicle receiving it (both wall clocks);
- ``step``: the vehicle model's step.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (0-100) of ``values``; NaN when there are none."""
    return float(np.percentile(np.asarray(values, dtype=np.float64), q)) if values else math.nan


def _ms(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.0f}"


@dataclass
class VehicleReport:
    """What ``letvic vehicle`` measured (written as ``runtime.json``).

    Attributes:
        frames: vehicle frames tracked (every frame of the split). expected_frames: the split's frames.
        fused_frames, vehicle_only_frames: with / without a fresh roadside message.
        age_ms, end_to_end_ms, transport_ms, step_ms: per fused frame / per frame / per accepted message /
            per frame (see the module docstring).
        received, accepted: messages that reached the guard, and those it accepted.
        out_of_order: accepted messages captured before one accepted earlier (reordered on the way).
        rejected: refusals by reason (forged, replayed, stale, malformed, oversized, incompatible), plus
            ``overflow`` (dropped by a full receive queue).
        bytes_received: payload bytes that arrived. seconds: wall time from the start to the last frame.
        receive_seconds: from the first to the last arrival of an accepted message (the rates are per second
            of it: a vehicle running behind its sweeps does not dilute them).
    """

    frames: int = 0
    expected_frames: int = 0
    fused_frames: int = 0
    vehicle_only_frames: int = 0
    age_ms: list[float] = field(default_factory=list)
    end_to_end_ms: list[float] = field(default_factory=list)
    transport_ms: list[float] = field(default_factory=list)
    step_ms: list[float] = field(default_factory=list)
    received: int = 0
    accepted: int = 0
    out_of_order: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    bytes_received: int = 0
    seconds: float = 0.0
    receive_seconds: float = 0.0

    def summary(self) -> dict:
        """The figures (percentiles, rates) without the per-frame lists."""
        out = {k: v for k, v in asdict(self).items() if not isinstance(v, list)}
        for name in ("age_ms", "end_to_end_ms", "transport_ms", "step_ms"):
            values = getattr(self, name)
            out[name] = {f"p{q}": percentile(values, q) for q in (50, 95, 99)} | {"mean": (
                float(np.mean(values)) if values else math.nan)}
        span = self.receive_seconds
        out["messages_per_s"] = (self.accepted - 1) / span if self.accepted > 1 and span > 0 else math.nan
        out["bytes_per_s"] = (self.bytes_received * (self.accepted - 1) / self.accepted / span
                              if self.accepted > 1 and span > 0 else math.nan)
        return out

    def status_line(self) -> str:
        """One line: frames, message age p50 / p99, received / dropped by reason."""
        dropped = " ".join(f"{k} {v}" for k, v in self.rejected.items() if v) or "none"
        return (f"frames {self.frames}/{self.expected_frames} (fused {self.fused_frames}, vehicle-only "
                f"{self.vehicle_only_frames}) | age p50 {_ms(percentile(self.age_ms, 50))} p99 "
                f"{_ms(percentile(self.age_ms, 99))} ms | end-to-end p50 {_ms(percentile(self.end_to_end_ms, 50))} ms"
                f" | received {self.received} accepted {self.accepted} | dropped: {dropped}")


@dataclass
class RoadsideReport:
    """What ``letvic roadside`` did.

    Attributes:
        sweeps: infrastructure sweeps in the schedule. sent: messages published (before link faults).
        late_skipped: sweeps skipped because they were already more than the lag bound overdue (a
            restarted or overloaded unit does not send a backlog). missing: sweeps whose files were missing.
        unsendable: sweeps whose features held a NaN (not sent).
        bytes_sent: message bytes published. compute_ms: per sent message, roadside half + encoding + signing.
        seconds: wall time of the replay.
    """

    sweeps: int = 0
    sent: int = 0
    late_skipped: int = 0
    missing: int = 0
    unsendable: int = 0
    bytes_sent: int = 0
    compute_ms: list[float] = field(default_factory=list)
    seconds: float = 0.0

    def status_line(self) -> str:
        return (f"sent {self.sent}/{self.sweeps} sweeps ({self.bytes_sent / 1e6:.1f} MB, "
                f"{self.bytes_sent / max(self.seconds, 1e-9) / 1e6:.2f} MB/s); skipped late {self.late_skipped}, "
                f"missing {self.missing}; roadside half + signing p50 {_ms(percentile(self.compute_ms, 50))} ms")
