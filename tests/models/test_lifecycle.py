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


def test_duplicate_floor_in_metres():
    boxes = torch.zeros(2, 9)
    boxes[:, 3], boxes[:, 4] = 0.6, 0.6  # pedestrians: 0.5 x sqrt(l w) = 0.3 m
    boxes[:, 0] = torch.tensor([0.0, 0.8])  # a birth 0.8 m from a live track
    c = _cands([0.5, 0.9], [True, False], [7, -1], [0, 0])
    c.boxes = boxes
    assert Lifecycle(TrackingConfig(duplicate_radius=0.5)).assign(c).keep.tolist() == [True, True]
    a = Lifecycle(TrackingConfig(duplicate_radius=0.5, duplicate_min_m=1.0)).assign(c)
    assert a.keep.tolist() == [True, False] and a.next_id == 10


def _car_boxes(xs, ys=None):
    boxes = torch.zeros(len(xs), 9)
    boxes[:, 3], boxes[:, 4] = 4.5, 1.9  # sqrt(l w) = 2.92 m
    boxes[:, 0] = torch.tensor(xs)
    if ys is not None:
        boxes[:, 1] = torch.tensor(ys)
    return boxes


def test_refresh_is_off_by_default():
    c = _cands([0.5, 0.9], [True, False], [7, -1], [0, 0])
    c.boxes = _car_boxes([0.0, 0.5])
    assert Lifecycle(TrackingConfig()).assign(c).box_from is None


def test_refresh_takes_nearest_detect_query_of_the_class_and_it_is_not_born():
    # track 0 at x=0; detect queries at 0.6 (nearest), 1.0 (further), 0.3 (other class), 20 (far away)
    c = _cands([0.5, 0.9, 0.95, 0.9, 0.9], [True, False, False, False, False], [7, -1, -1, -1, -1], [0] * 5)
    c.boxes = _car_boxes([0.0, 0.6, 1.0, 0.3, 20.0])
    c.labels = torch.tensor([0, 0, 0, 1, 0])
    a = Lifecycle(TrackingConfig(refresh_radius=0.5)).assign(c)  # radius 1.46 m for a car
    assert a.box_from.tolist() == [1, 1, 2, 3, 4]
    assert a.keep.tolist() == [True, False, True, True, True]  # query 1 refreshed track 7, so not born
    assert a.ids.tolist() == [7, -1, 10, 11, 12]


def test_refresh_needs_the_miss_score_and_the_radius():
    c = _cands([0.5, 0.3, 0.9], [True, False, False], [7, -1, -1], [0, 0, 0])
    c.boxes = _car_boxes([0.0, 0.2, 1.6])  # 0.2 m away but below miss_score 0.35; 1.6 m > 1.46 m
    a = Lifecycle(TrackingConfig(refresh_radius=0.5)).assign(c)
    assert a.box_from.tolist() == [0, 1, 2]
    wide = Lifecycle(TrackingConfig(refresh_radius=0.6)).assign(c)  # 1.75 m
    assert wide.box_from.tolist() == [2, 1, 2]


def test_one_detect_query_refreshes_one_track_best_track_first():
    # two live tracks either side of one detection: the better-scoring track (index 1) takes it
    c = _cands([0.5, 0.8, 0.9], [True, True, False], [7, 8, -1], [0, 0, 0])
    c.boxes = _car_boxes([-0.4, 0.5, 0.0])
    a = Lifecycle(TrackingConfig(refresh_radius=0.5)).assign(c)
    assert a.box_from.tolist() == [0, 2, 2]


def test_the_nearest_detection_refreshes_even_when_a_farther_one_scores_higher():
    c = _cands([0.5, 0.9, 0.6], [True, False, False], [7, -1, -1], [0, 0, 0])
    c.boxes = _car_boxes([0.0, 5.0, 0.3])
    a = Lifecycle(TrackingConfig(refresh_radius=2.0)).assign(c)  # 5.8 m: both within
    assert a.box_from.tolist() == [2, 1, 2]
    assert a.keep.tolist() == [True, True, False]


def test_duplicates_are_judged_on_the_refreshed_boxes():
    # track 0 at x=0 moves to its detection at x=1.2; the birth at x=2.4 (outside the refresh radius,
    # 2.4 m from the old box) is 1.2 m < 1.46 m from the refreshed box: a duplicate, not born
    c = _cands([0.5, 0.8, 0.9], [True, False, False], [7, -1, -1], [0, 0, 0])
    c.boxes = _car_boxes([0.0, 1.2, 2.4])
    dedup = Lifecycle(TrackingConfig(duplicate_radius=0.5)).assign(c)
    assert dedup.keep.tolist() == [True, False, True]  # without the refresh detection 2 is born
    a = Lifecycle(TrackingConfig(refresh_radius=0.5, duplicate_radius=0.5)).assign(c)
    assert a.box_from.tolist() == [1, 1, 2]
    assert a.keep.tolist() == [True, False, False]


def _ped_boxes(xs):
    boxes = torch.zeros(len(xs), 9)
    boxes[:, 3], boxes[:, 4] = 0.6, 0.6  # sqrt(l w) = 0.6 m
    boxes[:, 0] = torch.tensor(xs)
    return boxes


def test_refresh_min_m_widens_the_gate_of_small_objects():
    # a pedestrian track 0.8 m from its detection: 0.5 x 0.6 m = 0.3 m gate misses it, a 1 m floor does not
    c = _cands([0.5, 0.9], [True, False], [7, -1], [0, 0])
    c.boxes = _ped_boxes([0.0, 0.8])
    a = Lifecycle(TrackingConfig(refresh_radius=0.5)).assign(c)
    assert a.box_from.tolist() == [0, 1] and a.keep.tolist() == [True, True]  # a second identity is born
    b = Lifecycle(TrackingConfig(refresh_radius=0.5, refresh_min_m=1.0)).assign(c)
    assert b.box_from.tolist() == [1, 1] and b.keep.tolist() == [True, False]
    assert b.ids.tolist() == [7, -1] and b.next_id == 10


def test_refresh_score_lets_the_detection_confirm_a_sagging_track():
    # track 7 scores 0.2 (< miss 0.35) with 4 misses; a detection of 0.9 refreshes it
    c = _cands([0.2, 0.9], [True, False], [7, -1], [4, 0])
    c.boxes = _car_boxes([0.0, 0.5])
    own = Lifecycle(TrackingConfig(refresh_radius=0.5)).assign(c)
    assert own.scores is None
    assert own.keep.tolist() == [False, True] and own.ids.tolist() == [-1, 10]  # dies, a new identity is born
    a = Lifecycle(TrackingConfig(refresh_radius=0.5, refresh_score=True)).assign(c)
    assert a.box_from.tolist() == [1, 1]
    assert a.miss_counts.tolist()[0] == 0 and a.keep.tolist() == [True, False] and a.report.tolist() == [True, False]
    assert torch.allclose(a.scores, torch.tensor([0.9, 0.9]))
    assert a.ids.tolist() == [7, -1]


def test_refresh_score_never_lowers_a_track_score():
    c = _cands([0.8, 0.5], [True, False], [7, -1], [0, 0])
    c.boxes = _car_boxes([0.0, 0.5])
    a = Lifecycle(TrackingConfig(refresh_radius=0.5, refresh_score=True)).assign(c)
    assert a.box_from.tolist() == [1, 1] and torch.allclose(a.scores, torch.tensor([0.8, 0.5]))


def test_refresh_class_takes_a_detection_of_another_class_and_reports_its_class():
    # the carried query reads class 1 while the detection on the same object reads class 0
    c = _cands([0.2, 0.9], [True, False], [7, -1], [0, 0])
    c.boxes = _car_boxes([0.0, 0.5])
    c.labels = torch.tensor([1, 0])
    same = Lifecycle(TrackingConfig(refresh_radius=0.5, refresh_score=True)).assign(c)
    assert same.box_from.tolist() == [0, 1] and same.labels is None and same.ids.tolist() == [7, 10]
    a = Lifecycle(TrackingConfig(refresh_radius=0.5, refresh_score=True, refresh_class=True)).assign(c)
    assert a.box_from.tolist() == [1, 1] and a.ids.tolist() == [7, -1]
    assert a.labels.tolist() == [0, 0] and a.report.tolist() == [True, False]


def _moving_track(prior_x, prior_vx, now_x, dt=0.1):
    """One carried track (its previous box at ``prior_x`` moving at ``prior_vx``) and one far detect query."""
    c = _cands([0.8, 0.9], [True, False], [7, -1], [0, 0])
    c.boxes = _car_boxes([now_x, 30.0])
    c.boxes[:, 7] = 1.0  # the velocity head's output
    c.prior_boxes = _car_boxes([prior_x])
    c.prior_boxes[:, 7] = prior_vx
    c.dt = dt
    return c


def test_velocity_gain_is_off_by_default():
    assert Lifecycle(TrackingConfig()).assign(_moving_track(0.0, 2.0, 0.5)).velocity is None


def test_velocity_gain_moves_a_track_toward_its_measured_motion_and_leaves_births_alone():
    # measured: (0.5 - 0.0) m / 0.1 s = 5 m/s; previous estimate 2 m/s; gain 0.5 -> 3.5 m/s
    a = Lifecycle(TrackingConfig(velocity_gain=0.5)).assign(_moving_track(0.0, 2.0, 0.5))
    assert torch.allclose(a.velocity[:, 0], torch.tensor([3.5, 1.0]))  # the detect query keeps the head's
    assert torch.allclose(a.velocity[:, 1], torch.zeros(2))
    full = Lifecycle(TrackingConfig(velocity_gain=1.0)).assign(_moving_track(0.0, 2.0, 0.5))
    assert torch.allclose(full.velocity[0], torch.tensor([5.0, 0.0]))


def test_velocity_gain_caps_the_measured_speed_and_needs_time_to_pass():
    from letvic.models.lifecycle import MAX_MEASURED_SPEED

    a = Lifecycle(TrackingConfig(velocity_gain=1.0)).assign(_moving_track(0.0, 0.0, 20.0))  # 200 m/s
    assert torch.allclose(a.velocity[0], torch.tensor([MAX_MEASURED_SPEED, 0.0]))
    assert Lifecycle(TrackingConfig(velocity_gain=1.0)).assign(_moving_track(0.0, 0.0, 0.5, dt=0.0)).velocity is None


def test_velocity_gain_measures_on_the_refreshed_box():
    c = _moving_track(0.0, 0.0, 1.0)  # the track query drifted to 1.0; a detection sees the car at 0.3
    c.boxes[1, 0] = 0.3
    a = Lifecycle(TrackingConfig(velocity_gain=1.0, refresh_radius=0.5)).assign(c)
    assert a.box_from.tolist() == [1, 1] and torch.allclose(a.velocity[0], torch.tensor([3.0, 0.0]))


def test_velocity_gain_outside_zero_one_is_refused():
    import pytest

    from letvic.engine.trainer import TrainConfig
    from letvic.errors import ConfigError

    TrainConfig.for_preset("tiny", ["model.tracking.velocity_gain=1.0"])
    with pytest.raises(ConfigError, match=r"model\.tracking\.velocity_gain.*\[0, 1\]"):
        TrainConfig.for_preset("tiny", ["model.tracking.velocity_gain=1.5"])


def test_coasting_report_score_hides_unconfirmed_tracks_only():
    # track 7 is refreshed by the detection at 0.5; track 8 (x=20) is carried by its query alone
    c = _cands([0.5, 0.5, 0.9], [True, True, False], [7, 8, -1], [0, 0, 0])
    c.boxes = _car_boxes([0.0, 20.0, 0.5])
    base = dict(refresh_radius=0.5, report_score=0.25)
    assert Lifecycle(TrackingConfig(**base)).assign(c).report.tolist() == [True, True, False]
    a = Lifecycle(TrackingConfig(**base, coasting_report_score=0.6)).assign(c)
    assert a.report.tolist() == [True, False, False] and a.keep.tolist() == [True, True, False]  # 8 lives on
    c.scores[1] = 0.7  # a confident coasting track is still reported
    assert Lifecycle(TrackingConfig(**base, coasting_report_score=0.6)).assign(c).report.tolist() == [True, True, False]


def test_a_gain_outside_zero_one_is_refused_at_inference():
    import pytest

    from letvic.engine.inference import check_tracking_range
    from letvic.errors import ConfigError

    with pytest.raises(ConfigError, match=r"--set tracking.velocity_gain: expected a value in \[0, 1\]"):
        check_tracking_range("--set tracking.velocity_gain", "velocity_gain", 1.5)


def test_refresh_min_score_lets_a_detection_below_the_miss_score_refresh_instead_of_being_born():
    # track 7 at x=0; a detect query on its object at x=1.0 m scoring 0.32: >= birth 0.3, < miss 0.35
    def cands():
        c = _cands([0.5, 0.32], [True, False], [7, -1], [0, 0])
        c.boxes = _car_boxes([0.0, 1.0])
        return c

    base = dict(birth_score=0.3, miss_score=0.35, refresh_radius=0.5)
    old = Lifecycle(TrackingConfig(**base)).assign(cands())
    assert old.box_from.tolist() == [0, 1] and old.ids.tolist() == [7, 10]  # a second identity is born
    new = Lifecycle(TrackingConfig(**base, refresh_min_score=0.3)).assign(cands())
    assert new.box_from.tolist() == [1, 1] and new.ids.tolist() == [7, -1] and new.keep.tolist() == [True, False]
    with_min = Lifecycle(TrackingConfig(**base, refresh_min_score=0.33)).assign(cands())
    assert with_min.box_from.tolist() == [0, 1]  # the threshold is the option's, not the birth score


def test_refresh_min_score_outside_zero_one_is_refused():
    import pytest

    from letvic.engine.trainer import TrainConfig
    from letvic.errors import ConfigError

    TrainConfig.for_preset("tiny", ["model.tracking.refresh_min_score=0.25"])
    with pytest.raises(ConfigError, match=r"model\.tracking\.refresh_min_score.*\[0, 1\]"):
        TrainConfig.for_preset("tiny", ["model.tracking.refresh_min_score=1.5"])
    with pytest.raises(ConfigError, match=r"refresh_min_score.*finite"):
        TrainConfig.for_preset("tiny", ["model.tracking.refresh_min_score=nan"])


def test_class_votes_keep_a_track_in_the_class_of_its_history():
    # track 7 was a bicycle (class 1) for a while; this frame its query reads car (class 0) at 0.4 vs 0.35
    def cands(prior):
        c = _cands([0.4, 0.9], [True, False], [7, -1], [0, 0])
        c.probs = torch.tensor([[0.4, 0.35], [0.9, 0.1]])
        c.labels = torch.tensor([0, 0])
        c.prior_class_votes = prior
        return c

    history = torch.tensor([[0.1, 1.5]])
    off = Lifecycle(TrackingConfig()).assign(cands(history))
    assert off.labels is None and off.class_votes is None  # off: this frame's class, as released
    on = Lifecycle(TrackingConfig(class_vote_decay=0.5)).assign(cands(history))
    assert torch.allclose(on.class_votes, torch.tensor([[0.45, 1.1], [0.9, 0.1]]))
    assert on.labels.tolist() == [1, 0]  # the track stays a bicycle; the newborn is its own argmax
    fresh = Lifecycle(TrackingConfig(class_vote_decay=0.5)).assign(cands(None))  # no history yet
    assert fresh.labels.tolist() == [0, 0]
    # a long enough run of car evidence turns the track over
    votes = history
    for _ in range(4):
        votes = Lifecycle(TrackingConfig(class_vote_decay=0.5)).assign(cands(votes)).class_votes[:1]
    assert votes.argmax(-1).tolist() == [0]


def test_class_votes_follow_the_refreshing_detection():
    # track 7's query reads class 0; the detect query refreshing it reads class 1 strongly
    c = _cands([0.5, 0.8], [True, False], [7, -1], [0, 0])
    c.boxes = _car_boxes([0.0, 0.5])
    c.probs = torch.tensor([[0.5, 0.1], [0.1, 0.8]])
    c.labels = torch.tensor([0, 1])
    c.prior_class_votes = torch.tensor([[0.6, 0.0]])
    a = Lifecycle(TrackingConfig(refresh_radius=0.5, refresh_class=True, class_vote_decay=0.5)).assign(c)
    assert a.box_from.tolist() == [1, 1]
    assert torch.allclose(a.class_votes[0], torch.tensor([0.4, 0.8])) and a.labels[0] == 1


def test_class_vote_decay_outside_zero_one_is_refused():
    import pytest

    from letvic.engine.inference import check_tracking_range
    from letvic.engine.trainer import TrainConfig
    from letvic.errors import ConfigError

    TrainConfig.for_preset("tiny", ["model.tracking.class_vote_decay=0.8"])
    with pytest.raises(ConfigError, match=r"model\.tracking\.class_vote_decay.*\[0, 1\)"):
        TrainConfig.for_preset("tiny", ["model.tracking.class_vote_decay=1.0"])
    with pytest.raises(ConfigError, match=r"class_vote_decay.*finite"):
        TrainConfig.for_preset("tiny", ["model.tracking.class_vote_decay=nan"])
    with pytest.raises(ConfigError, match=r"--set tracking.class_vote_decay: expected a value in \[0, 1\)"):
        check_tracking_range("--set tracking.class_vote_decay", "class_vote_decay", 1.0)


def test_refresh_from_motion_gates_on_the_predicted_box_not_the_jumped_query():
    # track 7 was at x=0 moving +10 m/s; dt 0.1 s -> predicted x=1. Its query jumped to x=6 this frame,
    # beside detect query 2 (x=6.5, a neighbour); detect query 1 (x=1.2) is its own object
    def cands():
        c = _cands([0.6, 0.5, 0.5], [True, False, False], [7, -1, -1], [0, 0, 0])
        c.boxes = _car_boxes([6.0, 1.2, 6.5])
        prior = _car_boxes([0.0])
        prior[0, 7] = 10.0
        c.prior_boxes, c.dt = prior, 0.1
        return c

    base = dict(birth_score=0.3, refresh_radius=0.5, refresh_min_m=3.0)
    assert Lifecycle(TrackingConfig(**base)).assign(cands()).box_from.tolist() == [2, 1, 2]
    a = Lifecycle(TrackingConfig(**base, refresh_from_motion=True)).assign(cands())
    assert a.box_from.tolist() == [1, 1, 2] and a.ids.tolist() == [7, -1, 10]
