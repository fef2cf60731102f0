"""Pairwise 3-D IoU and generalised IoU (GIoU) of rotated boxes, vectorised in numpy.

Boxes rotate about +z only (yaw), so a box is a rotated rectangle in the ground plane extruded over
its height. For every pair (a_i, b_j):

- the ground-plane intersection is the convex polygon of: a's corners inside b, b's corners inside
  a, and the crossings of a's edges with b's edges; its area is the shoelace area of those points
  sorted by angle about their mean;
- the intersection volume is that area times the overlap of the two height intervals;
- the GIoU (Rezatofighi et al. 2019, in 3-D as AB3DMOT uses it) is
  ``IoU - (C - U) / C`` with U the union volume and C the volume of the enclosing shape: the convex
  hull of both boxes' ground-plane corners extruded from the lowest bottom to the highest top.

GIoU lies in (-1, 1]: 1 for identical boxes, below 0 for disjoint ones (the further apart, the
closer to -1), so it still ranks pairs that do not overlap. All pairs are evaluated at once, in
chunks of at most ``_CHUNK`` pairs to bound memory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from letvic.geometry.boxes import Boxes3D

#: largest number of box pairs evaluated in one vectorised block (~20 MB of temporaries)
_CHUNK = 2048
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


def _convex_hull_area(points: np.ndarray) -> np.ndarray:
    """Area of the convex hull of K points per set, for P sets at once.

    A directed edge i -> j of two distinct points is a counter-clockwise hull edge when every point
    lies left of or on the line through it, and the points on that line lie on the segment itself
    (so that collinear hull points give one maximal edge). Coincident points count once (the first).

    Args:
        points: (P, K, 2) points in metres.

    Returns:
        (P,) hull areas in square metres.
    """
    K = points.shape[1]
    x, y = points[..., 0], points[..., 1]
    # cross[p, a, b] = x_a X x_b; the (i, j, k) sum below expands (x_j - x_i) X (x_k - x_i)
    # without (P, K, K, K, 2) temporaries
    cross = x[:, :, None] * y[:, None, :] - y[:, :, None] * x[:, None, :]  # (P, K, K)
    length = np.linalg.norm(points[:, None, :, :] - points[:, :, None, :], axis=-1)  # (P, i, j): |x_j - x_i|
    earlier = np.tril(np.ones((K, K), dtype=bool), k=-1)  # earlier[i, j]: j < i
    canonical = ~((length < _EPS) & earlier[None]).any(axis=2)  # (P, K): no earlier duplicate
    # side[p, i, j, k] = (x_j - x_i) X (x_k - x_i): > 0 when k is left of the line i -> j
    side = cross[:, None, :, :] + cross[:, :, :, None] + cross.transpose(0, 2, 1)[:, :, None, :]
    tol = (_EPS * np.maximum(length, _EPS))[..., None]  # a distance of _EPS from the line
    # a point on the line lies on the segment when it is no further than |x_j - x_i| from both ends
    edge_len = length[:, :, :, None] + _EPS
    on_segment = (length[:, :, None, :] <= edge_len) & (length[:, None, :, :] <= edge_len)
    good_k = (side > tol) | ((side >= -tol) & on_segment)
    is_edge = good_k.all(axis=-1) & (length >= _EPS) & canonical[:, :, None] & canonical[:, None, :]
    return 0.5 * (cross * is_edge).sum(axis=(1, 2))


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
    area = np.empty(n * m)
    hull = np.empty(n * m)
    for start in range(0, n * m, _CHUNK):
        sl = slice(start, start + _CHUNK)
        origin = a.center[ia[sl], None, :2]  # work near the origin: world coordinates can be large
        pa, pb = ca[ia[sl]] - origin, cb[ib[sl]] - origin
        area[sl] = _convex_intersection_area(pa, pb)
        hull[sl] = _convex_hull_area(np.concatenate([pa, pb], axis=1))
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
