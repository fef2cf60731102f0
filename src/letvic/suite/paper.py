"""The margins the LET-VIC paper reports, to set beside the suite's own (results.md "Margins").

mAP and AMOTA margins are in points (x100 of the metric's difference), AMOTP margins are the plain
difference (negative: better). From the paper's experiments sections:

- LET-VIC - LET-V and LET-VIC - the best tracking-by-detection model (V2VNet, FFNet, PointPillars:
  "at least"): V2X-Seq-SPD, Table I, at 0 / 100 / 200 / 300 ms;
- CEC: LET-VIC with vs without calibration error compensation, Table III (V2X-Seq-SPD at 2 Hz, a 64-d
  model), at the same latencies;
- sparse cooperation: LET-VIC - LET-V on V2X-Sim (5 Hz, partial cooperation), no latency given (set
  against the suite's 0 ms row).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Margin:
    """A difference between two models: mAP and AMOTA in points, AMOTP as is (None: not reported)."""

    mAP: float | None  # noqa: N815 - the metric's name
    AMOTA: float | None  # noqa: N815
    AMOTP: float | None  # noqa: N815


LETVIC_OVER_LETV: dict[int, Margin] = {0: Margin(15.0, 17.3, -0.413), 100: Margin(12.3, 16.4, -0.397),
                                       200: Margin(9.8, 14.6, -0.338), 300: Margin(7.0, 10.3, -0.302)}
LETVIC_OVER_BEST_TBD: dict[int, Margin] = {0: Margin(13.7, 13.1, -0.122), 100: Margin(12.3, 12.1, -0.117),
                                           200: Margin(11.0, 12.7, -0.100), 300: Margin(8.5, 9.2, -0.063)}
CEC_OVER_NONE: dict[int, Margin] = {0: Margin(6.4, 4.7, -0.038), 100: Margin(7.5, 5.5, -0.079),
                                    200: Margin(5.0, 1.8, -0.044), 300: Margin(5.2, 4.2, -0.042)}
SPARSE_LETVIC_OVER_LETV: dict[int, Margin] = {0: Margin(2.2, 6.7, None)}
