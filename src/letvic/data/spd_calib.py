"""V2X-Seq-SPD calibration files: parse each JSON layout to a 4x4 transform and write it back.

The three LiDAR chains (REFERENCE section 4):

================================  ===========================================  =====================
file (per frame id)               JSON layout                                  transform
================================  ===========================================  =====================
vehicle-side/calib/               ``{"transform": {"rotation": 3x3,            T_novatel_from_lidar
lidar_to_novatel/{id}.json        "translation": 3}}``
vehicle-side/calib/               ``{"rotation": 3x3, "translation": 3}``      T_world_from_novatel
novatel_to_world/{id}.json
infrastructure-side/calib/        ``{"rotation": 3x3, "translation": 3}``      T_world_from_lidar
virtuallidar_to_world/{id}.json                                                (virtual LiDAR)
================================  ===========================================  =====================

Translations are accepted nested ``[[x], [y], [z]]`` (as the dataset writes them) or flat
``[x, y, z]``; they are written nested. Rotations that are slightly non-orthonormal (real
infrastructure calibrations deviate by ~1e-3) are replaced by the nearest rotation; a matrix that is
far from any rotation is an error. Written values follow :mod:`letvic.data.precision`: rotation
entries to 1e-10, translations to 1e-6 m. Also home of :func:`read_json`, the one JSON loader of the SPD
reader, so that every malformed file raises the same :class:`DataFormatError`.
"""

from __future__ import annotations

import enum
import json
from pathlib import Path
from typing import Any

import numpy as np

from letvic.data.precision import LENGTH_DECIMALS, UNIT_DECIMALS, fixed_list
from letvic.errors import DataFormatError
from letvic.geometry.transforms import is_rigid, make_transform, orthonormalize

#: Largest deviation ``max|R^T R - I|`` that is silently re-orthonormalised; beyond it the file is rejected.
MAX_ROTATION_DEVIATION: float = 0.05


class CalibKind(enum.Enum):
    """One calibration chain of SPD; the value is the folder name under ``<side>/calib/``."""

    LIDAR_TO_NOVATEL = "lidar_to_novatel"
    NOVATEL_TO_WORLD = "novatel_to_world"
    VIRTUALLIDAR_TO_WORLD = "virtuallidar_to_world"

    @property
    def wrapped(self) -> bool:
        """True when rotation / translation sit under a top-level ``"transform"`` key."""
        return self is CalibKind.LIDAR_TO_NOVATEL


def read_json(path: str | Path) -> Any:
    """Load a JSON file.

    Raises:
        DataFormatError: the file is missing, unreadable, not UTF-8, nested too deeply, or not valid
            JSON (with the line and column).
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        raise DataFormatError(path, "file does not exist") from None
    except json.JSONDecodeError as exc:
        raise DataFormatError(path, f"malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
    except UnicodeDecodeError as exc:
        raise DataFormatError(path, f"not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    except RecursionError:
        raise DataFormatError(path, "JSON nested too deeply to parse") from None
    except OSError as exc:
        raise DataFormatError(path, f"cannot read file ({exc.strerror or exc})") from None


def write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as JSON (parents created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(obj, fh)


def transform_from_json(obj: Any, path: str | Path, field_prefix: str = "") -> np.ndarray:
    """4x4 transform from a ``{"rotation": 3x3, "translation": 3 or 3x1}`` mapping.

    Args:
        obj: the decoded JSON mapping.
        path: the file it came from (for error messages).
        field_prefix: JSON path of ``obj`` inside the file ("transform." or "").

    Returns:
        (4, 4) float64, rotation re-orthonormalised when slightly off.

    Raises:
        DataFormatError: a key is missing, a shape is wrong, a value is not finite, or the rotation is
            far from orthonormal.
    """
    if not isinstance(obj, dict):
        raise DataFormatError(path, f"expected a JSON object, got {type(obj).__name__}", field=field_prefix.rstrip(".") or None)
    for key in ("rotation", "translation"):
        if key not in obj:
            raise DataFormatError(path, f"missing key {key!r}", field=field_prefix + key)
    try:
        R = np.asarray(obj["rotation"], dtype=np.float64)
    except (TypeError, ValueError):
        raise DataFormatError(path, "expected a 3x3 list of numbers", field=field_prefix + "rotation") from None
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise DataFormatError(path, f"expected a finite 3x3 list of numbers, got shape {R.shape}",
                              field=field_prefix + "rotation")
    try:
        t = np.asarray(obj["translation"], dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise DataFormatError(path, "expected [x, y, z] or [[x], [y], [z]]", field=field_prefix + "translation") from None
    if t.shape != (3,) or not np.isfinite(t).all():
        raise DataFormatError(path, f"expected 3 finite numbers [x, y, z] or [[x], [y], [z]], got {t.size} values",
                              field=field_prefix + "translation")
    with np.errstate(over="ignore", invalid="ignore"):  # entries near 1e308 overflow: refused below, not warned
        deviation = float(np.abs(R.T @ R - np.eye(3)).max())
    if not deviation <= MAX_ROTATION_DEVIATION or np.linalg.det(R) <= 0:
        raise DataFormatError(path, f"rotation is not a rotation matrix (max |R^T R - I| = {deviation:.3g}, "
                              f"det = {np.linalg.det(R):.3g})", field=field_prefix + "rotation")
    T = make_transform(R, t)
    if not is_rigid(T, atol=1e-9):
        T[:3, :3] = orthonormalize(R)
    return T


def transform_to_json(T: np.ndarray) -> dict[str, list]:
    """``{"rotation": 3x3, "translation": [[x], [y], [z]]}`` of a 4x4 transform (SPD's nested layout).

    Rotation entries are rounded to ``UNIT_DECIMALS`` (1e-10), translations (metres) to
    ``LENGTH_DECIMALS`` (1e-6 m): :mod:`letvic.data.precision`.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"transform must be 4x4, got {T.shape}")
    return {
        "rotation": [fixed_list(row, UNIT_DECIMALS) for row in T[:3, :3]],
        "translation": [[v] for v in fixed_list(T[:3, 3], LENGTH_DECIMALS)],
    }


def read_calibration(path: str | Path, kind: CalibKind) -> np.ndarray:
    """Parse one SPD calibration file of the given chain.

    Returns:
        (4, 4) ``T_<dst>_from_<src>`` of the chain (e.g. ``T_novatel_from_lidar`` for
        LIDAR_TO_NOVATEL: the file's name reads source-to-destination).

    Raises:
        DataFormatError: missing file, malformed JSON or a bad field (named in the message).
    """
    obj = read_json(path)
    if kind.wrapped:
        if not isinstance(obj, dict) or "transform" not in obj:
            raise DataFormatError(path, 'expected {"transform": {"rotation", "translation"}}', field="transform")
        return transform_from_json(obj["transform"], path, "transform.")
    return transform_from_json(obj, path)


def calibration_to_json(T: np.ndarray, kind: CalibKind) -> dict[str, Any]:
    """The JSON object SPD stores for chain ``kind``."""
    body = transform_to_json(T)
    return {"transform": body} if kind.wrapped else body


def write_calibration(path: str | Path, T: np.ndarray, kind: CalibKind) -> None:
    """Write the (4, 4) transform of chain ``kind`` in SPD's layout (nested translation)."""
    write_json(path, calibration_to_json(T, kind))
