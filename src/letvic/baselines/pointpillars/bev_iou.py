"""Pairwise rotated bird's-eye-view IoU of ground-plane rectangles, for anchor assignment and NMS.

A BEV box is ``(x, y, l, w, yaw)`` (metres, radians; l along the heading). Only pairs whose
circumscribed circles meet are clipped (the others have no overlap), so an anchor grid of tens of
thousands of boxes against a few dozen objects costs only the few hundred pairs near each object.
The polygon clipping itself is AB3DMOT's vectorised convex intersection
(:mod:`letvic.baselines.ab3dmot.iou3d`), which is tested against shapely.
"""

from __future__ import annotations

import numpy as np

from letvic.baselines.ab3dmot.iou3d import _CHUNK, _convex_intersection_area


def bev_corners(boxes: np.ndarray) -> np.ndarray:
    """(N, 5) ``x, y, l, w, yaw`` -> (N, 4, 2) counter-clockwise corners (front-left first)."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
    hl, hw = b[:, 2] / 2, b[:, 3] / 2
    lx = np.stack([hl, -hl, -hl, hl], axis=1)
    ly = np.stack([hw, hw, -hw, -hw], axis=1)
    c, s = np.cos(b[:, 4])[:, None], np.sin(b[:, 4])[:, None]
    return np.stack([lx * c - ly * s + b[:, None, 0], lx * s + ly * c + b[:, None, 1]], axis=-1)


def bev_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) rotated BEV IoU of every pair of ``a`` (N, 5) and ``b`` (M, 5) boxes ``x, y, l, w, yaw``."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 5)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 5)
    n, m = a.shape[0], b.shape[0]
    iou = np.zeros((n, m))
    if n == 0 or m == 0:
        return iou
    ra = 0.5 * np.hypot(a[:, 2], a[:, 3])
    rb = 0.5 * np.hypot(b[:, 2], b[:, 3])
    gap = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    ia, ib = np.nonzero(gap <= ra[:, None] + rb[None, :] + 1e-6)
    if ia.size == 0:
        return iou
    ca, cb = bev_corners(a), bev_corners(b)
    area_a, area_b = a[:, 2] * a[:, 3], b[:, 2] * b[:, 3]
    inter = np.empty(ia.size)
    for start in range(0, ia.size, _CHUNK):
        sl = slice(start, start + _CHUNK)
        origin = a[ia[sl], None, :2]  # clip near the origin: world-scale coordinates lose precision
        inter[sl] = _convex_intersection_area(ca[ia[sl]] - origin, cb[ib[sl]] - origin)
    union = area_a[ia] + area_b[ib] - inter
    iou[ia, ib] = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
    return iou
