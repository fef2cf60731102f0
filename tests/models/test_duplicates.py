"""Centre-distance duplicate suppression (class-wise, size-relative radius, priority first)."""

import torch

from letvic.models.duplicates import suppress_duplicates


def _boxes(xy, size=(4.5, 1.9)):
    b = torch.zeros(len(xy), 9)
    b[:, :2] = torch.tensor(xy, dtype=torch.float32)
    b[:, 3], b[:, 4], b[:, 5] = size[0], size[1], 1.6
    return b


def test_close_same_class_suppressed_far_or_other_class_kept():
    # radius 0.5 x sqrt(4.5 x 1.9) = 1.46 m
    boxes = _boxes([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [0.5, 0.0]])
    labels = torch.tensor([0, 0, 0, 1])
    keep = suppress_duplicates(boxes, labels, torch.tensor([0.9, 0.8, 0.7, 0.6]), 0.5)
    assert keep.tolist() == [True, False, True, True]


def test_the_better_one_survives_and_chains_do_not_cascade():
    boxes = _boxes([[0.0, 0.0], [1.2, 0.0], [2.4, 0.0]])
    labels = torch.zeros(3, dtype=torch.long)
    # 1 is suppressed by 2 (better); 0 is 2.4 m from 2 -> kept (1 being gone does not matter)
    assert suppress_duplicates(boxes, labels, torch.tensor([0.5, 0.6, 0.9]), 0.5).tolist() == [True, False, True]


def test_priority_beats_score_and_zero_radius_keeps_all():
    boxes = _boxes([[0.0, 0.0], [0.5, 0.0]])
    labels = torch.zeros(2, dtype=torch.long)
    scores = torch.tensor([0.4, 0.95])
    assert suppress_duplicates(boxes, labels, scores, 0.5, priority=torch.tensor([True, False])).tolist() == [True, False]
    assert suppress_duplicates(boxes, labels, scores, 0.5).tolist() == [False, True]
    assert suppress_duplicates(boxes, labels, scores, 0.0).tolist() == [True, True]


def test_radius_follows_the_object_size():
    peds = _boxes([[0.0, 0.0], [0.5, 0.0]], size=(0.6, 0.6))  # radius 0.3 m: two people 0.5 m apart
    assert suppress_duplicates(peds, torch.zeros(2, dtype=torch.long), torch.tensor([0.9, 0.8]), 0.5).all()


def test_metre_floor_of_the_radius():
    peds = _boxes([[0.0, 0.0], [0.5, 0.0], [1.5, 0.0]], size=(0.6, 0.6))  # 0.5 x sqrt(l x w) = 0.3 m
    labels, scores = torch.zeros(3, dtype=torch.long), torch.tensor([0.9, 0.8, 0.7])
    assert suppress_duplicates(peds, labels, scores, 0.5, min_radius_m=0.0).all()
    assert suppress_duplicates(peds, labels, scores, 0.5, min_radius_m=1.0).tolist() == [True, False, True]
    cars = _boxes([[0.0, 0.0], [1.0, 0.0]])  # 1.46 m, above the floor: the floor changes nothing
    assert suppress_duplicates(cars, labels[:2], scores[:2], 0.5, min_radius_m=0.5).tolist() == [True, False]
    assert suppress_duplicates(peds, labels, scores, 0.0, min_radius_m=1.0).all()  # radius 0: off
