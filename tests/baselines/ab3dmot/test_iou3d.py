import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPoint, Polygon

from letvic.baselines.ab3dmot import giou_3d, iou3d, iou_3d, pairwise_overlap
from letvic.geometry import Boxes3D


def reference(a: Boxes3D, b: Boxes3D) -> tuple[np.ndarray, np.ndarray]:
    """IoU and GIoU with shapely polygons, pair by pair (independent of the vectorised code)."""
    ca, cb = a.corners_bev(), b.corners_bev()
    iou = np.zeros((len(a), len(b)))
    giou = np.zeros((len(a), len(b)))
    for i in range(len(a)):
        for j in range(len(b)):
            pa, pb = Polygon(ca[i]), Polygon(cb[j])
            lo_a, hi_a = a.center[i, 2] - a.size[i, 2] / 2, a.center[i, 2] + a.size[i, 2] / 2
            lo_b, hi_b = b.center[j, 2] - b.size[j, 2] / 2, b.center[j, 2] + b.size[j, 2] / 2
            # a fixed-precision overlay: shapely's default one can return points for boxes with
            # collinear edges at 45 degrees (e.g. two nested boxes sharing their long sides)
            area = shapely.intersection(pa, pb, grid_size=1e-12).area
            inter = area * max(0.0, min(hi_a, hi_b) - max(lo_a, lo_b))
            union = np.prod(a.size[i]) + np.prod(b.size[j]) - inter
            hull = MultiPoint([tuple(p) for p in np.concatenate([ca[i], cb[j]])]).convex_hull.area
            enclosing = hull * (max(hi_a, hi_b) - min(lo_a, lo_b))
            iou[i, j] = inter / union
            giou[i, j] = iou[i, j] - (enclosing - union) / enclosing
    return iou, giou


def random_boxes(rng, n, spread=3.0, offset=(0.0, 0.0)):
    center = rng.uniform(-spread, spread, (n, 3)) + np.r_[offset, 0.0]
    return Boxes3D(center, rng.uniform(0.3, 5.0, (n, 3)), rng.uniform(-np.pi, np.pi, n))


def test_random_pairs_match_shapely():
    rng = np.random.default_rng(7)
    a, b = random_boxes(rng, 25), random_boxes(rng, 30)
    iou_ref, giou_ref = reference(a, b)
    o = pairwise_overlap(a, b)
    assert o.iou.shape == (25, 30)
    assert (iou_ref > 0).mean() > 0.3 and (iou_ref == 0).any()  # the sample has both kinds of pairs
    np.testing.assert_allclose(o.iou, iou_ref, atol=1e-9)
    np.testing.assert_allclose(o.giou, giou_ref, atol=1e-9)
    np.testing.assert_allclose(iou_3d(a, b), iou_ref, atol=1e-9)
    np.testing.assert_allclose(giou_3d(a, b), giou_ref, atol=1e-9)


def test_identical_boxes():
    rng = np.random.default_rng(1)
    a = random_boxes(rng, 10)
    np.testing.assert_allclose(np.diag(iou_3d(a, a)), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.diag(giou_3d(a, a)), 1.0, atol=1e-12)
    # the same boxes with the heading flipped: the corners coincide only up to rounding
    flipped = Boxes3D(a.center, a.size, a.yaw + np.pi)
    np.testing.assert_allclose(np.diag(iou_3d(a, flipped)), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.diag(giou_3d(a, flipped)), 1.0, atol=1e-12)


def test_disjoint_boxes():
    a = Boxes3D([[0.0, 0.0, 0.0]], [[2.0, 2.0, 2.0]], [0.0])
    b = Boxes3D([[4.0, 0.0, 0.0], [0.0, 0.0, 5.0], [30.0, 30.0, 0.0]], [[2.0, 2.0, 2.0]] * 3, [0.3, 0.0, 1.0])
    iou_ref, giou_ref = reference(a, b)
    np.testing.assert_allclose(iou_3d(a, b), 0.0)
    g = giou_3d(a, b)
    np.testing.assert_allclose(g, giou_ref, atol=1e-9)
    assert (g < 0).all()
    assert g[0, 2] < g[0, 0]  # further apart -> lower GIoU
    # hand value for the axis-aligned pair stacked in z: U = 16, C = 2 x 2 x 7 = 28
    assert g[0, 1] == pytest.approx(-(28 - 16) / 28)


def test_nested_boxes():
    big = Boxes3D([[0.0, 0.0, 0.0]], [[6.0, 4.0, 3.0]], [0.4])
    small = Boxes3D([[0.5, 0.2, 0.1]], [[2.0, 1.0, 1.0]], [0.9])
    iou_ref, giou_ref = reference(small, big)
    assert iou_3d(small, big)[0, 0] == pytest.approx(2.0 / 72.0)
    # the enclosing shape is the big box itself, so GIoU = IoU
    assert giou_3d(small, big)[0, 0] == pytest.approx(2.0 / 72.0)
    np.testing.assert_allclose(giou_3d(small, big), giou_ref, atol=1e-12)


def test_rotated_boxes():
    square = Boxes3D([[0.0, 0.0, 0.0]], [[2.0, 2.0, 1.0]], [0.0])
    sizes = [[2.0, 2.0, 1.0], [2.0, 2.0, 1.0], [4.0, 1.0, 1.0]]
    turned = Boxes3D([[0.0, 0.0, 0.0]] * 3, sizes, [np.pi / 2, np.pi / 4, 0.7])
    iou_ref, giou_ref = reference(square, turned)
    assert iou_3d(square, turned)[0, 0] == pytest.approx(1.0)  # a square turned 90 degrees is itself
    # square and the same square at 45 degrees: octagon of area 8 (sqrt 2 - 1), union 8 - that
    octagon = 8.0 * (np.sqrt(2.0) - 1.0)
    assert iou_3d(square, turned)[0, 1] == pytest.approx(octagon / (8.0 - octagon))
    np.testing.assert_allclose(iou_3d(square, turned), iou_ref, atol=1e-9)
    np.testing.assert_allclose(giou_3d(square, turned), giou_ref, atol=1e-9)


def test_touching_and_collinear_edges():
    a = Boxes3D([[0.0, 0.0, 0.0]], [[2.0, 2.0, 2.0]], [0.0])
    b = Boxes3D([[2.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 1.0, 0.0]], [[2.0, 2.0, 2.0]] * 3, [0.0, 0.0, 0.0])
    iou_ref, giou_ref = reference(a, b)
    np.testing.assert_allclose(iou_3d(a, b), iou_ref, atol=1e-9)
    np.testing.assert_allclose(giou_3d(a, b), giou_ref, atol=1e-9)
    assert iou_3d(a, b)[0, 1] == pytest.approx(1.0 / 3.0)


def test_large_world_coordinates():
    rng = np.random.default_rng(3)
    a, b = random_boxes(rng, 8), random_boxes(rng, 9)
    shift = np.r_[2.7e5, -4.1e6, 30.0]
    a_far = Boxes3D(a.center + shift, a.size, a.yaw, frame="world")
    b_far = Boxes3D(b.center + shift, b.size, b.yaw, frame="world")
    np.testing.assert_allclose(giou_3d(a_far, b_far), giou_3d(a, b), atol=1e-6)


def test_many_pairs_are_chunked_consistently(monkeypatch):
    rng = np.random.default_rng(5)
    a, b = random_boxes(rng, 70, spread=6.0), random_boxes(rng, 40, spread=6.0)
    monkeypatch.setattr(iou3d, "_CHUNK", 97)  # 2800 pairs in many uneven blocks
    full = giou_3d(a, b)
    rows = np.vstack([giou_3d(a.select(np.array([i])), b) for i in range(0, 70, 7)])
    np.testing.assert_allclose(full[::7], rows, atol=1e-12)


def test_empty_and_mismatched_frames():
    a = Boxes3D([[0.0, 0.0, 0.0]], [[2.0, 2.0, 2.0]], [0.0])
    assert giou_3d(a, Boxes3D.empty()).shape == (1, 0)
    assert iou_3d(Boxes3D.empty(), a).shape == (0, 1)
    with pytest.raises(ValueError, match="different frames"):
        giou_3d(a, Boxes3D([[0.0, 0.0, 0.0]], [[2.0, 2.0, 2.0]], [0.0], frame="world"))


grid = st.integers(-6, 6).map(lambda k: 0.5 * k)
side = st.integers(1, 8).map(lambda k: 0.5 * k)
heading = st.integers(-4, 3).map(lambda k: k * np.pi / 4)
box = st.tuples(grid, grid, grid, side, side, side, heading)


@given(st.lists(box, min_size=2, max_size=2))
@settings(max_examples=150, deadline=None)
def test_grid_aligned_pairs_match_shapely(pair):
    # centres, sizes and headings on a coarse grid: shared edges, collinear and coincident corners
    (a, b) = [Boxes3D([v[:3]], [v[3:6]], [v[6]]) for v in pair]
    iou_ref, giou_ref = reference(a, b)
    np.testing.assert_allclose(iou_3d(a, b), iou_ref, atol=1e-9)
    np.testing.assert_allclose(giou_3d(a, b), giou_ref, atol=1e-9)
    np.testing.assert_allclose(giou_3d(b, a), giou_3d(a, b).T, atol=1e-12)
    assert -1.0 <= giou_3d(a, b)[0, 0] <= 1.0 + 1e-12


def test_nested_boxes_sharing_edges_at_45_degrees():
    # shapely's default overlay returns two points here (area 0); the answer is the small box
    a = Boxes3D([[-1.5, -1.5, 0.0]], [[2.0, 1.5, 0.5]], [-np.pi / 4])
    b = Boxes3D([[-1.5, -1.5, 0.0]], [[1.5, 1.5, 0.5]], [-np.pi / 4])
    assert iou_3d(a, b)[0, 0] == pytest.approx(0.75)
    assert giou_3d(a, b)[0, 0] == pytest.approx(0.75)
