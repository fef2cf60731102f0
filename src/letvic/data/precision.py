"""The fixed precision of every float letvic writes to a file: one rule, so that output is the same on any CPU.

Floats computed through numpy / torch differ between CPUs in their last bits (libm, SIMD kernels,
BLAS, FMA contraction): ``-1.1195229730548681`` on one machine is ``-1.1195229730548686`` on
another. Written at full precision, such noise changes the bytes of a file, and a regenerated
fixture or results file no longer equals the committed one. Every writer of letvic therefore
rounds its floats to a fixed number of decimals that lies far below the accuracy of the data and
far above float noise (about 1e-16 relative):

=====================================  ==========================  =================================
quantity                               written to                  constant
=====================================  ==========================  =================================
lengths (metres): positions, sizes,    1e-6 m                      ``LENGTH_DECIMALS = 6``
translations, offsets; speeds (m/s)
angles (radians): yaw, alpha           1e-9 rad                    ``ANGLE_DECIMALS = 9``
rotation-matrix entries, quaternion    1e-10                       ``UNIT_DECIMALS = 10``
components (dimensionless, <= 1)
scores, metrics and other values of    1e-9                        ``VALUE_DECIMALS = 9``
metrics / summary files
PCD fields x, y, z (m), intensity      a multiple of 1e-5, then    ``POINT_DECIMALS = 5``
                                       float32
timestamps                             integer microseconds        (``spd_writer.timestamp_to_spd``)
=====================================  ==========================  =================================

``UNIT_DECIMALS`` is one digit finer than the angles so that a rotation read back is rigid within
the reader's 1e-9 (no re-orthonormalisation of letvic's own calibration files). A negative zero is
written as ``0.0`` (a value of -1e-17 on one CPU and +1e-17 on another would otherwise give
``-0.0`` against ``0.0``).

Rounding uses only IEEE-exact operations (a multiplication by a power of ten, ``rint``, a division
by it), so it gives the same double on every CPU; two inputs that differ by float noise round to
the same value unless they straddle a rounding boundary, which happens with a probability of about
``noise / step`` (1e-9 for a 10 m coordinate at 1e-6 m, per value). Comparisons of written files
against committed ones therefore still allow one step of difference (see tests/data/test_fixture.py).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

#: Decimals of lengths (metres) and speeds (m/s): 1 micrometre.
LENGTH_DECIMALS: int = 6
#: Decimals of angles (radians): 1 nanoradian.
ANGLE_DECIMALS: int = 9
#: Decimals of rotation-matrix entries and quaternion components (dimensionless, |v| <= 1).
UNIT_DECIMALS: int = 10
#: Decimals of scores, metrics and the other values of metrics / summary files.
VALUE_DECIMALS: int = 9
#: Decimals of the PCD fields x, y, z (metres) and intensity before their float32 cast: 10 micrometres.
POINT_DECIMALS: int = 5


def fixed_array(values: Any, decimals: int) -> np.ndarray:
    """``values`` as float64, rounded to ``decimals`` decimal places (the module's rule; no negative zero).

    NaN and infinities pass through unchanged.
    """
    scale = 10.0 ** decimals
    return np.rint(np.asarray(values, dtype=np.float64) * scale) / scale + 0.0


def fixed(value: float, decimals: int) -> float:
    """One float rounded to ``decimals`` decimal places (see :func:`fixed_array`)."""
    return float(fixed_array(value, decimals))


def fixed_list(values: Iterable[float], decimals: int) -> list[float]:
    """A flat list of floats rounded to ``decimals`` decimal places."""
    return [float(v) for v in fixed_array(list(values), decimals).reshape(-1)]


def fixed_tree(obj: Any, decimals: int = VALUE_DECIMALS) -> Any:
    """A copy of a JSON-ready structure with every float rounded to ``decimals`` places.

    Dicts, lists and tuples (returned as lists) are walked; Python and numpy floats are rounded;
    bools, ints, strings, None and other objects are returned unchanged (so that ``json.dumps(...,
    default=str)`` still sees them).
    """
    if isinstance(obj, dict):
        return {k: fixed_tree(v, decimals) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [fixed_tree(v, decimals) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return fixed(float(obj), decimals)
    return obj


def fixed_points(points: Any) -> np.ndarray:
    """(N, C) points (x, y, z in metres, intensity, ...) on the 1e-5 grid, as float32.

    Apply it where points computed in float64 are cast to float32 (the cast alone would pass float
    noise on whenever a value lies near the middle between two float32 numbers). It is idempotent:
    points already on the grid come back unchanged, bit for bit.
    """
    return fixed_array(points, POINT_DECIMALS).astype(np.float32)
