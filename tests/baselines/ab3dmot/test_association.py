import numpy as np
import pytest

from letvic.baselines.ab3dmot import AffinityMetric, Matcher, affinity, associate
from letvic.geometry import Boxes3D

# greedy takes (0, 0) = 0.9 first and is left with (1, 1) = 0.1; the optimum is (0, 1) + (1, 0) = 1.65
A = np.array([[0.9, 0.8], [0.85, 0.1]])


def test_hungarian_maximises_total_affinity():
    r = associate(A, threshold=-1.0, matcher=Matcher.HUNGARIAN)
    np.testing.assert_array_equal(r.matches, [[0, 1], [1, 0]])
    assert r.unmatched_detections.size == 0 and r.unmatched_tracks.size == 0


def test_greedy_takes_best_pair_first():
    r = associate(A, threshold=-1.0, matcher=Matcher.GREEDY)
    np.testing.assert_array_equal(r.matches, [[0, 0], [1, 1]])


@pytest.mark.parametrize("matcher", list(Matcher))
def test_threshold_drops_weak_pairs(matcher):
    r = associate(A, threshold=0.5, matcher=matcher)
    for d, t in r.matches:
        assert A[d, t] >= 0.5
    if matcher is Matcher.GREEDY:
        np.testing.assert_array_equal(r.matches, [[0, 0]])
        np.testing.assert_array_equal(r.unmatched_detections, [1])
        np.testing.assert_array_equal(r.unmatched_tracks, [1])


@pytest.mark.parametrize("matcher", list(Matcher))
def test_rectangular_and_empty(matcher):
    r = associate(np.array([[0.1, 0.7, 0.3]]), threshold=0.0, matcher=matcher)
    np.testing.assert_array_equal(r.matches, [[0, 1]])
    np.testing.assert_array_equal(r.unmatched_tracks, [0, 2])
    r = associate(np.zeros((3, 0)), threshold=0.0, matcher=matcher)
    assert r.matches.shape == (0, 2)
    np.testing.assert_array_equal(r.unmatched_detections, [0, 1, 2])
    r = associate(np.zeros((0, 2)), threshold=0.0, matcher=matcher)
    np.testing.assert_array_equal(r.unmatched_tracks, [0, 1])


def test_bad_affinity_matrix():
    with pytest.raises(ValueError):
        associate(np.array([[np.nan]]), threshold=0.0)
    with pytest.raises(ValueError):
        associate(np.zeros(3), threshold=0.0)


def test_random_matrices_each_index_once():
    rng = np.random.default_rng(0)
    for _ in range(20):
        M = rng.uniform(-1, 1, (rng.integers(1, 8), rng.integers(1, 8)))
        for matcher in Matcher:
            r = associate(M, threshold=-0.2, matcher=matcher)
            assert len(set(r.matches[:, 0])) == len(r.matches) == len(set(r.matches[:, 1]))
            assert len(r.matches) + len(r.unmatched_detections) == M.shape[0]
            assert len(r.matches) + len(r.unmatched_tracks) == M.shape[1]
            assert (M[r.matches[:, 0], r.matches[:, 1]] >= -0.2).all()
        h = associate(M, -1.0, Matcher.HUNGARIAN)
        g = associate(M, -1.0, Matcher.GREEDY)
        assert M[h.matches[:, 0], h.matches[:, 1]].sum() >= M[g.matches[:, 0], g.matches[:, 1]].sum() - 1e-12


def test_affinity_metrics():
    dets = Boxes3D([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]], [[4.0, 2.0, 1.5]] * 2, [0.0, 0.0])
    trks = Boxes3D([[0.0, 0.0, 0.0]], [[4.0, 2.0, 1.5]], [0.0])
    np.testing.assert_allclose(affinity(dets, trks, AffinityMetric.DIST_3D), [[0.0], [-5.0]])
    g = affinity(dets, trks, AffinityMetric.GIOU_3D)
    assert g[0, 0] == pytest.approx(1.0) and g[1, 0] < 0
