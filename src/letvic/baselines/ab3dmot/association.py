"""Data association of detections to tracks: affinities (3-D GIoU or centre distance) and matching.

An affinity matrix is (D, T) for D detections and T tracks, larger is better. A pair may be matched
only when its affinity is >= the threshold. Two matchers:

- ``hungarian``: the assignment maximising the total affinity (``scipy.optimize.linear_sum_assignment``),
  after which pairs below the threshold are dropped;
- ``greedy``: repeatedly take the remaining pair of highest affinity (ties broken by the lower
  detection, then track index) while it is above the threshold.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from letvic.baselines.ab3dmot.iou3d import giou_3d
from letvic.geometry.boxes import Boxes3D


class Matcher(enum.Enum):
    """How detections are assigned to tracks."""

    HUNGARIAN = "hungarian"
    GREEDY = "greedy"


class AffinityMetric(enum.Enum):
    """The affinity of a detection and a predicted track box."""

    #: 3-D generalised IoU, in [-1, 1]
    GIOU_3D = "giou_3d"
    #: minus the 3-D distance between box centres, in metres (<= 0)
    DIST_3D = "dist_3d"


@dataclass(frozen=True)
class Association:
    """The result of matching D detections to T tracks.

    Attributes:
        matches: (K, 2) int64 pairs ``(detection index, track index)``, sorted by detection index.
        unmatched_detections: (D - K,) int64 detection indices, ascending.
        unmatched_tracks: (T - K,) int64 track indices, ascending.
    """

    matches: np.ndarray
    unmatched_detections: np.ndarray
    unmatched_tracks: np.ndarray


def affinity(detections: Boxes3D, tracks: Boxes3D, metric: AffinityMetric) -> np.ndarray:
    """(D, T) affinity of every detection box and track box (same frame) under ``metric``."""
    match metric:
        case AffinityMetric.GIOU_3D:
            return giou_3d(detections, tracks)
        case AffinityMetric.DIST_3D:
            if detections.frame != tracks.frame:
                raise ValueError(f"boxes are in different frames: {detections.frame!r} and {tracks.frame!r}")
            diff = detections.center[:, None, :] - tracks.center[None, :, :]
            return -np.linalg.norm(diff, axis=-1)
    raise ValueError(f"unknown affinity metric {metric!r}; expected one of {[m.value for m in AffinityMetric]}")


def associate(affinity_matrix: np.ndarray, threshold: float, matcher: Matcher = Matcher.HUNGARIAN) -> Association:
    """Match detections (rows) to tracks (columns) of a (D, T) affinity matrix.

    Args:
        affinity_matrix: (D, T) affinities, larger is better; must be finite.
        threshold: pairs with affinity below this are never matched (GIoU: -0.2 for cars).
        matcher: Hungarian (optimal total affinity) or greedy.
    """
    A = np.asarray(affinity_matrix, dtype=np.float64)
    if A.ndim != 2:
        raise ValueError(f"affinity matrix must be 2-D (detections, tracks), got shape {A.shape}")
    if not np.isfinite(A).all():
        raise ValueError("affinity matrix has non-finite entries")
    D, T = A.shape
    if D == 0 or T == 0:
        rows = cols = np.zeros(0, dtype=np.int64)
    else:
        match matcher:
            case Matcher.HUNGARIAN:
                rows, cols = linear_sum_assignment(A, maximize=True)
            case Matcher.GREEDY:
                rows, cols = _greedy(A, threshold)
            case _:
                raise ValueError(f"unknown matcher {matcher!r}; expected one of {[m.value for m in Matcher]}")
        keep = A[rows, cols] >= threshold
        rows, cols = np.asarray(rows, dtype=np.int64)[keep], np.asarray(cols, dtype=np.int64)[keep]
    order = np.argsort(rows, kind="stable")
    matches = np.stack([rows[order], cols[order]], axis=1).astype(np.int64).reshape(-1, 2)
    return Association(
        matches=matches,
        unmatched_detections=np.setdiff1d(np.arange(D), matches[:, 0]).astype(np.int64),
        unmatched_tracks=np.setdiff1d(np.arange(T), matches[:, 1]).astype(np.int64),
    )


def _greedy(A: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Greedy matching: pairs by descending affinity, each row and column used once."""
    D, T = A.shape
    flat = np.lexsort((np.tile(np.arange(T), D), np.repeat(np.arange(D), T), -A.reshape(-1)))
    used_r = np.zeros(D, dtype=bool)
    used_c = np.zeros(T, dtype=bool)
    rows, cols = [], []
    for k in flat:
        r, c = divmod(int(k), T)
        if A[r, c] < threshold:
            break
        if used_r[r] or used_c[c]:
            continue
        used_r[r] = used_c[c] = True
        rows.append(r)
        cols.append(c)
        if len(rows) == min(D, T):
            break
    return np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
