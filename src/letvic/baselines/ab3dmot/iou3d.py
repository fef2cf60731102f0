"""Pairwise 3-D IoU and generalised IoU (GIoU) of rotated boxes, vectorised in numpy.

Boxes rotate about +z only (yaw), so a box is a rotated rectangle in the ground plane extruded over
its height. For every pair (a_i, b_j):

- the ground-plane intersection is the convex polygon of: a's corners inside b, b's corners inside
  a, and the crossings of a's edges with b's edges; its area is the shoelace area of those points
  sorted by angle about their mean (only pairs whose circumscribed circles meet are clipped; the
  others have no intersection);
- the intersection volume is that area times the overlap of the two height intervals;
- the GIoU (Rezatofighi et al. 2019, in 3-D as AB3DMOT uses it) is
  ``IoU - (C - U) / C`` with U the union volume and C the volume of the enclosing shape: the convex
  hull of both boxes' ground-plane corners (Andrew's monotone chain on the 8 corners, run for all
  pairs at once) extruded from the lowest bottom to the highest top.

GIoU lies in (-1, 1]: 1 for identical boxes, below 0 for disjoint ones (the further apart, the
closer to -1), so it still ranks pairs that do not overlap. All pairs are evaluated at once, in
chunks of at most ``_CHUNK`` pairs to bound memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from letvic.geometry.boxes import Boxes3D

#: largest number of box pairs evaluated in one vectorised block (a few MB per temporary array)
_CHUNK = 8192
#: geometric tolerance in metres for "on the edge" / "the same point" tests
_EPS = 1e-9


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """z-component of the 2-D cross product over the last axis (size 2)."""
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def _convex_intersection_area(pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Area of the intersection of convex quadrilaterals.

    Args:
        pa, pb: (P, 4, 2) counter-clockwise corners of P pairs of quadrilaterals (metres).

    Returns:
        (P,) intersection areas in square metres.
    """
    P = pa.shape[0]
    ea = np.roll(pa, -1, axis=1) - pa  # (P, 4, 2) edge vectors a_k -> a_{k+1}
    eb = np.roll(pb, -1, axis=1) - pb

    def inside(points: np.ndarray, verts: np.ndarray, edges: np.ndarray) -> np.ndarray:
        # points (P, K, 2) inside the CCW polygon verts/edges (P, 4, 2): left of (or on) every edge
        rel = points[:, :, None, :] - verts[:, None, :, :]  # (P, K, 4, 2)
        side = _cross(edges[:, None, :, :], rel) / np.maximum(np.linalg.norm(edges, axis=-1), _EPS)[:, None, :]
        return (side >= -_EPS).all(axis=-1)

    a_in_b = inside(pa, pb, eb)  # (P, 4)
    b_in_a = inside(pb, pa, ea)

    # crossings of segment a_k + t ea_k with b_l + u eb_l, t, u in [0, 1]
    r = ea[:, :, None, :]  # (P, 4, 1, 2)
    s = eb[:, None, :, :]  # (P, 1, 4, 2)
    qp = pb[:, None, :, :] - pa[:, :, None, :]  # (P, 4, 4, 2)
    denom = _cross(r, s)  # (P, 4, 4)
    ok = np.abs(denom) > 1e-12
    safe = np.where(ok, denom, 1.0)
    t = _cross(qp, s) / safe
    u = _cross(qp, r) / safe
    hit = ok & (t >= -_EPS) & (t <= 1 + _EPS) & (u >= -_EPS) & (u <= 1 + _EPS)
    crossing = pa[:, :, None, :] + t[..., None] * r  # (P, 4, 4, 2)

    points = np.concatenate([pa, pb, crossing.reshape(P, 16, 2)], axis=1)  # (P, 24, 2)
    valid = np.concatenate([a_in_b, b_in_a, hit.reshape(P, 16)], axis=1)  # (P, 24)
    count = valid.sum(axis=1)
    centre = (points * valid[..., None]).sum(axis=1) / np.maximum(count, 1)[:, None]
    rel = points - centre[:, None, :]
    angle = np.where(valid, np.arctan2(rel[..., 1], rel[..., 0]), np.inf)
    order = np.argsort(angle, axis=1, kind="stable")
    rel = np.take_along_axis(rel, order[..., None], axis=1)
    # invalid points sorted last: repeat the last valid point so that they add nothing to the sum
    idx = np.minimum(np.arange(24)[None, :], np.maximum(count - 1, 0)[:, None])
    rel = np.take_along_axis(rel, idx[..., None], axis=1)
    area = 0.5 * np.abs(_cross(rel, np.roll(rel, -1, axis=1)).sum(axis=1))
    return np.where(count >= 3, area, 0.0)


def _chain_twice_area(points: np.ndarray) -> np.ndarray:
    """Twice the signed area swept by one monotone chain (Andrew's algorithm) of sorted points.

    Builds, for every set at once, the chain that turns strictly left (points are pushed on a
    stack; the top is popped while it does not make a left turn with the new point) and returns
    the sum of ``h_i X h_{i+1}`` over its edges.

    Args:
        points: (P, K, 2) points of each set, already in the chain's order.

    Returns:
        (P,) twice the chain's contribution to the shoelace area.
    """
    P, K, _ = points.shape
    rows = np.arange(P)
    stack = np.zeros_like(points)
    size = np.zeros(P, dtype=np.int64)
    for k in range(K):
        p = points[:, k]
        for _ in range(k):  # at most k pops
            a = stack[rows, np.maximum(size - 2, 0)]
            b = stack[rows, np.maximum(size - 1, 0)]
            pop = (size >= 2) & (_cross(b - a, p - a) <= 0.0)
            if not pop.any():
                break
            size -= pop
        stack[rows, size] = p
        size += 1
    edge = _cross(stack[:, :-1], stack[:, 1:])  # (P, K - 1)
    return (edge * (np.arange(1, K)[None, :] < size[:, None])).sum(axis=1)


def _convex_hull_area(points: np.ndarray) -> np.ndarray:
    """Area of the convex hull of K points per set, for P sets at once (Andrew's monotone chain).

    The points are sorted by (x, y); the lower hull is the left-turning chain from the first to the
    last point, the upper hull the one back. Near-collinear or coincident points may be kept or
    dropped by rounding, which changes the area only by the (vanishing) triangles they span.

    Args:
        points: (P, K, 2) points in metres.

    Returns:
        (P,) hull areas in square metres.
    """
    order = np.lexsort((points[..., 1], points[..., 0]), axis=-1)  # by x, then y
    pts = np.take_along_axis(points, order[..., None], axis=1)
    P = pts.shape[0]
    both = _chain_twice_area(np.concatenate([pts, pts[:, ::-1]], axis=0))  # lower and upper hull at once
    return 0.5 * (both[:P] + both[P:])


@dataclass(frozen=True)
class PairwiseOverlap:
    """Overlap measures of every pair of two box sets (N boxes ``a`` x M boxes ``b``).

    Attributes:
        intersection: (N, M) intersection volumes in m^3.
        union: (N, M) union volumes in m^3.
        enclosing: (N, M) volumes of the enclosing shape (ground-plane convex hull x joint height) in m^3.
    """

    intersection: np.ndarray
    union: np.ndarray
    enclosing: np.ndarray

    @property
    def iou(self) -> np.ndarray:
        """(N, M) 3-D IoU in [0, 1] (0 where the union is empty)."""
        return np.where(self.union > 0, self.intersection / np.where(self.union > 0, self.union, 1.0), 0.0)

    @property
    def giou(self) -> np.ndarray:
        """(N, M) 3-D GIoU in [-1, 1]."""
        enc = np.where(self.enclosing > 0, self.enclosing, 1.0)
        return self.iou - np.where(self.enclosing > 0, (self.enclosing - self.union) / enc, 0.0)


def pairwise_overlap(a: Boxes3D, b: Boxes3D) -> PairwiseOverlap:
    """Intersection, union and enclosing volumes of every pair of boxes of ``a`` and ``b``.

    Args:
        a: N boxes; b: M boxes, in the same frame (yaw about +z, size (l, w, h), centre the box centre).

    Raises:
        ValueError: if the frames differ.
    """
    if a.frame != b.frame:
        raise ValueError(f"boxes are in different frames: {a.frame!r} and {b.frame!r}")
    n, m = len(a), len(b)
    if n == 0 or m == 0:
        z = np.zeros((n, m))
        return PairwiseOverlap(z, z.copy(), z.copy())
    ia, ib = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    ia, ib = ia.reshape(-1), ib.reshape(-1)
    ca, cb = a.corners_bev(), b.corners_bev()  # (N, 4, 2), (M, 4, 2)
    # only pairs whose circumscribed circles meet can intersect in the ground plane
    radius_a = 0.5 * np.hypot(a.size[:, 0], a.size[:, 1])
    radius_b = 0.5 * np.hypot(b.size[:, 0], b.size[:, 1])
    gap = np.linalg.norm(a.center[ia, :2] - b.center[ib, :2], axis=1)
    near = np.flatnonzero(gap <= radius_a[ia] + radius_b[ib] + 1e-6)
    area = np.zeros(n * m)
    hull = np.empty(n * m)
    for start in range(0, n * m, _CHUNK):
        sl = slice(start, start + _CHUNK)
        origin = a.center[ia[sl], None, :2]  # work near the origin: world coordinates can be large
        hull[sl] = _convex_hull_area(np.concatenate([ca[ia[sl]] - origin, cb[ib[sl]] - origin], axis=1))
    for start in range(0, near.size, _CHUNK):
        idx = near[start : start + _CHUNK]
        origin = a.center[ia[idx], None, :2]
        area[idx] = _convex_intersection_area(ca[ia[idx]] - origin, cb[ib[idx]] - origin)
    area, hull = area.reshape(n, m), hull.reshape(n, m)

    bottom_a = (a.center[:, 2] - a.size[:, 2] / 2)[:, None]
    top_a = (a.center[:, 2] + a.size[:, 2] / 2)[:, None]
    bottom_b = (b.center[:, 2] - b.size[:, 2] / 2)[None, :]
    top_b = (b.center[:, 2] + b.size[:, 2] / 2)[None, :]
    overlap_h = np.clip(np.minimum(top_a, top_b) - np.maximum(bottom_a, bottom_b), 0.0, None)
    joint_h = np.maximum(top_a, top_b) - np.minimum(bottom_a, bottom_b)
    inter = area * overlap_h
    vol_a = np.prod(a.size, axis=1)[:, None]
    vol_b = np.prod(b.size, axis=1)[None, :]
    union = vol_a + vol_b - inter
    return PairwiseOverlap(inter, union, hull * joint_h)


def iou_3d(a: Boxes3D, b: Boxes3D) -> np.ndarray:
    """(N, M) 3-D IoU of every pair of boxes of ``a`` (N) and ``b`` (M)."""
    return pairwise_overlap(a, b).iou


def giou_3d(a: Boxes3D, b: Boxes3D) -> np.ndarray:
    """(N, M) 3-D GIoU of every pair of boxes of ``a`` (N) and ``b`` (M), in [-1, 1]."""
    return pairwise_overlap(a, b).giou
