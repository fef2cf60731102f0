import torch

from letvic.models.config import TrackingConfig
from letvic.models.lifecycle import Lifecycle
from letvic.models.track_state import QueryCandidates


def _cands(scores, is_track, ids, misses, next_id=10):
    n = len(scores)
    return QueryCandidates(
        is_track=torch.tensor(is_track), ids=torch.tensor(ids), miss_counts=torch.tensor(misses),
        class_logits=torch.zeros(1, n, 2), box_codes=torch.zeros(1, n, 10), scores=torch.tensor(scores),
        labels=torch.zeros(n, dtype=torch.long), boxes=torch.zeros(n, 9), next_id=next_id)


def test_birth_at_threshold_only():
    lc = Lifecycle(TrackingConfig())
    a = lc.assign(_cands([0.4, 0.39, 0.9], [False] * 3, [-1] * 3, [0] * 3))
    assert a.keep.tolist() == [True, False, True]
    assert a.ids.tolist() == [10, -1, 11] and a.next_id == 12
    assert a.report.tolist() == [True, False, True]


def test_miss_counting_reset_and_death():
    cfg = TrackingConfig(max_misses=5)
    lc = Lifecycle(cfg)
    # track 3 has 4 misses and misses again -> dies; track 4 has 4 misses but scores 0.35 -> reset
    a = lc.assign(_cands([0.2, 0.35, 0.34], [True, True, True], [3, 4, 5], [4, 4, 0]))
    assert a.miss_counts.tolist() == [5, 0, 1]
    assert a.keep.tolist() == [False, True, True]
    assert a.ids.tolist() == [-1, 4, 5]
    # reported only when live and >= report score: track 5 is live (1 miss) but not reported
    assert a.report.tolist() == [False, True, False]
    assert a.next_id == 10


def test_track_lives_through_misses_over_frames():
    cfg = TrackingConfig(max_misses=3)
    lc = Lifecycle(cfg)
    misses, alive = 0, []
    for _ in range(4):
        a = lc.assign(_cands([0.1], [True], [7], [misses]))
        misses = int(a.miss_counts[0])
        alive.append(bool(a.keep[0]))
    assert alive == [True, True, False, False]


def test_custom_thresholds():
    lc = Lifecycle(TrackingConfig(birth_score=0.8, report_score=0.6, miss_score=0.5))
    a = lc.assign(_cands([0.7, 0.85, 0.55], [False, False, True], [-1, -1, 1], [0, 0, 0]))
    assert a.keep.tolist() == [False, True, True]
    assert a.report.tolist() == [False, True, False]


def test_duplicate_births_and_tracks_suppressed_when_enabled():
    boxes = torch.zeros(4, 9)
    boxes[:, 3], boxes[:, 4] = 4.5, 1.9
    boxes[:, 0] = torch.tensor([0.0, 0.5, 10.0, 10.6])  # birth 1 sits on track 0; track 3 sits on track 2
    c = _cands([0.5, 0.9, 0.8, 0.6], [True, False, True, True], [7, -1, 8, 9], [0, 0, 0, 0])
    c.boxes = boxes
    plain = Lifecycle(TrackingConfig()).assign(c)
    assert plain.keep.tolist() == [True, True, True, True]
    a = Lifecycle(TrackingConfig(duplicate_radius=0.5)).assign(c)
    assert a.keep.tolist() == [True, False, True, False]  # the live track wins over the better birth
    assert a.ids.tolist() == [7, -1, 8, -1] and a.next_id == 10
