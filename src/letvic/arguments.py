"""argparse ``type=`` converters for numeric command-line flags: finite, and in range where it matters.

``p.add_argument("--seconds", type=number(float, above=0))`` refuses ``nan``, ``inf``, ``-1`` and
``0`` while the command line is parsed: argparse exits with status 2 and one line naming the flag
and what was expected (``argument --seconds: expected a finite number > 0, got 'nan'``). A value
that passes is exactly what ``float(text)`` / ``int(text)`` would give.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def number(kind: type = float, *, above: float | None = None, at_least: float | None = None,
           at_most: float | None = None) -> Callable[[str], float | int]:
    """A converter of ``kind`` (int or float) that refuses non-finite values and values out of range.

    Args:
        kind: int or float.
        above: the value must be > this (exclusive lower bound).
        at_least: the value must be >= this (inclusive lower bound).
        at_most: the value must be <= this (inclusive upper bound).
    """
    parts = []
    if above is not None:
        parts.append(f"> {above:g}")
    if at_least is not None:
        parts.append(f">= {at_least:g}")
    if at_most is not None:
        parts.append(f"<= {at_most:g}")
    what = ("an integer" if kind is int else "a finite number") + (" " + " and ".join(parts) if parts else "")

    def convert(text: str) -> float | int:
        try:
            value = kind(text)
        except (TypeError, ValueError, OverflowError):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if (not math.isfinite(value) or (above is not None and not value > above)
                or (at_least is not None and not value >= at_least) or (at_most is not None and not value <= at_most)):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    convert.__name__ = kind.__name__
    return convert
