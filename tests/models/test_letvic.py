"""Shape contracts and edge cases of LETVIC.step (tiny preset)."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from letvic.data.structures import CooperativeFrame, ObjectLabels
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import make_transform
from letvic.models.complexity import synthetic_frame
from letvic.models.config import TrackingConfig, tiny
from letvic.models.criterion import ClipMatcher
from letvic.models.letvic import LETVIC, StepOutput
from letvic.models.lifecycle import Lifecycle
from letvic.models.track_state import TrackState


@pytest.fixture(autouse=True, scope="module")
def _one_thread():
    """Many small ops: one thread is much faster than two on a shared 2-core machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _gt(n=2) -> ObjectLabels:
    centre = np.array([[10.0, 3.0, -1.0], [-12.0, -6.0, -1.0], [25.0, 20.0, -1.0]])[:n]
    return ObjectLabels(Boxes3D(centre, np.tile([4.5, 1.9, 1.6], (n, 1)), np.zeros(n), np.zeros((n, 2))),
                        class_name=["car"] * n, track_id=[str(i) for i in range(n)])


def _frame(t=0.0, n_points=3000, infrastructure=True, gt=2, inf_points=None, seed=0) -> CooperativeFrame:
    f = synthetic_frame(tiny(), n_points, seed=seed, with_infrastructure=infrastructure)
    veh = replace(f.vehicle, timestamp=t, T_world_from_ego=make_transform(np.eye(3), [2.0 * t, 0.0, 0.0]))
    inf = f.infrastructure
    if inf is not None and inf_points is not None:
        inf = replace(inf, points=inf_points)
    return CooperativeFrame(veh, inf, f.T_veh_from_inf, f.latency_s, _gt(gt))


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return LETVIC(tiny())


def _check(out: StepOutput, model: LETVIC, n_tracks: int):
    cfg = model.cfg
    L, Q, K = cfg.decoder.num_layers, cfg.decoder.num_queries, cfg.num_classes
    n = Q + n_tracks
    assert out.class_logits.shape == (L, n, K)
    assert out.box_codes.shape == (L, n, 10)
    assert out.references.shape == (L + 1, n, 3)
    assert out.query_ids.shape == (n,) and out.is_track.shape == (n,)
    assert int(out.is_track.sum()) == n_tracks and bool(out.is_track[:n_tracks].all())
    assert out.boxes.shape == (n, 9) and out.scores.shape == (n,)
    h, w = cfg.encoder.bev_shape
    assert out.bev.shape == (1, h * w, cfg.encoder.embed_dims)
    assert isinstance(out.state, TrackState) and out.state.bev is not None and not out.state.bev.requires_grad
    assert torch.isfinite(out.class_logits).all() and torch.isfinite(out.box_codes).all()


def _train_clip(model, frames):
    model.train()
    matcher = ClipMatcher(model.cfg.loss, model.cfg.num_classes)
    state = model.initial_state()
    outs = []
    for f in frames:
        out = model.step(f, state, matcher)
        _check(out, model, len(state))
        assert out.assignment.loss is not None and out.assignment.iou is not None
        state = out.state
        outs.append(out)
    return matcher.clip_loss(), outs


def test_training_clip_with_both_sides(model):
    model.zero_grad()
    loss, outs = _train_clip(model, [_frame(0.0), _frame(0.1, seed=1)])
    assert torch.isfinite(loss.total) and loss.cls.shape == (model.cfg.decoder.num_layers,)
    loss.total.backward()
    for name in ("vehicle_pillars", "infrastructure_pillars", "trunk", "encoder", "decoder", "heads",
                 "query_embedding", "reference_points"):
        grads = [p.grad for p in getattr(model, name).parameters() if p.grad is not None]
        assert grads and any(g.abs().sum() > 0 for g in grads), f"no gradient reaches {name}"
    assert outs[1].state.T_world_from_veh is not None and outs[1].state.timestamp == 0.1


@pytest.mark.parametrize("case", ["no_infrastructure", "infrastructure_out_of_range", "empty_clouds", "zero_gt"])
def test_edge_cases_give_finite_losses(model, case):
    if case == "no_infrastructure":
        frames = [_frame(0.0, infrastructure=False), _frame(0.1, infrastructure=False)]
    elif case == "infrastructure_out_of_range":
        far = np.array([[-30.0, 0.0, 0.0, 10.0]] * 50 + [[50.0, 80.0, 0.0, 1.0]] * 50, dtype=np.float32)
        frames = [_frame(0.0, inf_points=far), _frame(0.1, inf_points=far)]
    elif case == "empty_clouds":
        empty = np.zeros((0, 4), np.float32)
        frames = [replace(_frame(t, inf_points=empty), vehicle=replace(_frame(t).vehicle, points=empty))
                  for t in (0.0, 0.1)]
    else:
        frames = [_frame(0.0, gt=0), _frame(0.1, gt=0)]
    model.zero_grad()
    loss, _ = _train_clip(model, frames)
    assert torch.isfinite(loss.total)
    loss.total.backward()
    assert all(torch.isfinite(p.grad).all() for p in model.parameters() if p.grad is not None)


def test_let_v_is_the_path_of_a_missing_infrastructure_frame(model):
    torch.manual_seed(1)
    let_v = LETVIC(model.cfg.vehicle_only())
    assert let_v.infrastructure_pillars is None
    missing = let_v.load_state_dict(model.state_dict(), strict=False)
    assert not missing.missing_keys
    model.eval(), let_v.eval()
    frame = _frame(0.0)
    no_inf = CooperativeFrame(frame.vehicle, None, None, 0.0, frame.gt)
    with torch.no_grad():
        a = let_v.step(frame, let_v.initial_state(), Lifecycle(model.cfg.tracking))
        b = model.step(no_inf, model.initial_state(), Lifecycle(model.cfg.tracking))
        c = model.step(frame, model.initial_state(), Lifecycle(model.cfg.tracking))
    assert torch.allclose(a.class_logits, b.class_logits, atol=1e-5)
    assert torch.allclose(a.box_codes, b.box_codes, atol=1e-4)
    assert not torch.allclose(a.class_logits, c.class_logits, atol=1e-5)  # infrastructure changes LET-VIC


def test_inference_carries_tracks_ids_and_previous_bev(model):
    model.eval()
    lc = Lifecycle(TrackingConfig(birth_score=0.0, miss_score=0.0, report_score=0.0))
    with torch.no_grad():
        s0 = model.initial_state()
        o1 = model.step(_frame(0.0), s0, lc)
        _check(o1, model, 0)
        assert o1.assignment.loss is None
        q = model.cfg.decoder.num_queries
        assert len(o1.state) == q and o1.state.ids.tolist() == list(range(q)) and o1.state.next_id == q
        o2 = model.step(_frame(0.1, seed=1), o1.state, lc)
        _check(o2, model, q)
        assert o2.query_ids[:q].tolist() == list(range(q))
        assert o2.query_ids[q:].tolist() == list(range(q, 2 * q))
        rep = o2.tracked_objects(model.cfg.classes)
        assert len(rep.boxes) == 2 * q and rep.boxes.frame == "vehicle_lidar"
        assert set(rep.class_names) <= set(model.cfg.classes) and rep.track_ids.dtype == np.int64
        dets = o2.detections(model.cfg.classes, min_score=0.0, max_boxes=5)
        assert len(dets) == 5 and np.all(np.diff(dets.scores) <= 0)
        # the previous BEV is used at inference unless disabled (the release's behaviour)
        no_prev = LETVIC(replace(model.cfg, encoder=replace(model.cfg.encoder, use_prev_bev_at_inference=False)))
        no_prev.load_state_dict(model.state_dict())
        no_prev.eval()
        o2b = no_prev.step(_frame(0.1, seed=1), o1.state, lc)
        o2c = no_prev.step(_frame(0.1, seed=1), replace(o1.state, bev=None), lc)
    assert torch.allclose(o2b.bev, o2c.bev, atol=1e-6)
    assert not torch.allclose(o2.bev, o2b.bev, atol=1e-6)


def test_detections_with_more_classes_per_query(model):
    """``classes_per_query`` 2: each box also under its next most probable class, at that probability; the
    duplicate removal and the cut run over all (box, class) candidates; the reported classes come first."""
    model.eval()
    with torch.no_grad():
        out = model.step(_frame(0.0), model.initial_state(), Lifecycle(TrackingConfig(birth_score=0.0)))
    classes = ("car", "pedestrian", "bicycle")
    boxes = torch.zeros(3, 9)
    boxes[:, 3:5] = 2.0
    boxes[1, 0] = boxes[2, 0] = 10.0  # queries 1 and 2 on one object (0.8 m apart), query 0 elsewhere
    boxes[2, 1] = 0.8
    probs = torch.tensor([[0.9, 0.05, 0.3], [0.2, 0.1, 0.6], [0.1, 0.5, 0.45]])
    out = replace(out, boxes=boxes, class_probs=probs, scores=torch.tensor([0.9, 0.6, 0.5]),
                  labels=torch.tensor([0, 2, 1]))
    one = out.detections(classes, min_score=0.0)
    assert list(one.class_names) == ["car", "bicycle", "pedestrian"] and np.allclose(one.scores, [0.9, 0.6, 0.5])
    two = out.detections(classes, min_score=0.0, classes_per_query=2)
    assert list(two.class_names) == ["car", "bicycle", "pedestrian", "bicycle", "bicycle", "car"]
    assert np.allclose(two.scores, [0.9, 0.6, 0.5, 0.45, 0.3, 0.2])
    assert np.allclose(two.boxes.center[:, 0], [0, 10, 10, 10, 0, 10])
    # query 2's bicycle hypothesis (0.45) lies within 0.5 x sqrt(2 x 2) m of query 1's bicycle (0.6): a duplicate
    dedup = out.detections(classes, min_score=0.25, duplicate_radius=0.5, classes_per_query=2)
    assert list(dedup.class_names) == ["car", "bicycle", "pedestrian", "bicycle"]
    assert np.allclose(dedup.scores, [0.9, 0.6, 0.5, 0.3])
    assert len(out.detections(classes, min_score=0.0, max_boxes=4, classes_per_query=3)) == 4
    assert len(out.detections(classes, min_score=0.0, classes_per_query=10)) == 9  # at most K classes each


def test_tracked_objects_with_more_classes_per_track(model):
    """``classes_per_track`` 2: each reported track also under its next most likely class by its votes (else
    its probabilities), scored ``score x v_class / v_reported``, every entry's id ``track_id x K + class``."""
    model.eval()
    with torch.no_grad():
        out = model.step(_frame(0.0), model.initial_state(), Lifecycle(TrackingConfig(birth_score=0.0)))
    classes = ("car", "pedestrian", "bicycle")
    boxes = torch.zeros(3, 9)
    boxes[:, 0] = torch.tensor([0.0, 10.0, 20.0])
    probs = torch.tensor([[0.9, 0.05, 0.3], [0.2, 0.1, 0.6], [0.1, 0.5, 0.45]])
    out = replace(out, boxes=boxes, class_probs=probs, scores=torch.tensor([0.9, 0.6, 0.5]),
                  labels=torch.tensor([0, 2, 1]), query_ids=torch.tensor([7, 8, -1]),
                  report=torch.tensor([True, True, False]))
    one = out.tracked_objects(classes)
    assert one.track_ids.tolist() == [7, 8] and list(one.class_names) == ["car", "bicycle"]
    two = out.tracked_objects(classes, classes_per_track=2)  # no votes: this frame's probabilities
    assert list(two.class_names) == ["car", "bicycle", "bicycle", "car"]
    assert two.track_ids.tolist() == [7 * 3 + 0, 8 * 3 + 2, 7 * 3 + 2, 8 * 3 + 0]
    assert np.allclose(two.scores, [0.9, 0.6, 0.9 * 0.3 / 0.9, 0.6 * 0.2 / 0.6])
    assert np.allclose(two.boxes.center[:, 0], [0, 10, 0, 10])
    # with votes: the ranking and the shares are the votes' (track 8 reports the bicycle, votes favour the car)
    votes = torch.tensor([[1.0, 0.5, 0.0], [1.5, 0.0, 1.2], [0.0, 1.0, 0.0]])
    voted = replace(out, assignment=replace(out.assignment, class_votes=votes)).tracked_objects(classes, 2)
    assert list(voted.class_names) == ["car", "bicycle", "pedestrian", "car"]
    assert np.allclose(voted.scores, [0.9, 0.6, 0.9 * 0.5, 0.6])  # a share is capped at 1
    assert voted.track_ids.tolist() == [21, 26, 22, 24]
    assert len(out.tracked_objects(classes, classes_per_track=10)) == 6  # at most K classes each


class _RefreshFirstTrack:
    """The lifecycle, then track 0 takes detect query ``source``'s box (as ``refresh_radius`` would)."""

    def __init__(self, source: int) -> None:
        self.lifecycle = Lifecycle(TrackingConfig(birth_score=0.0, miss_score=0.0, report_score=0.0))
        self.source = source

    def assign(self, candidates, gt):
        a = self.lifecycle.assign(candidates, gt)
        box_from = torch.arange(len(candidates))
        box_from[0] = self.source
        return replace(a, box_from=box_from)


def test_a_refreshed_track_reports_and_carries_the_detect_query_box(model):
    model.eval()
    plain = Lifecycle(TrackingConfig(birth_score=0.0, miss_score=0.0, report_score=0.0))
    with torch.no_grad():
        o1 = model.step(_frame(0.0), model.initial_state(), plain)
        t = len(o1.state)
        o2 = model.step(_frame(0.1, seed=1), o1.state, plain)
        source = t + 3  # a detect query
        o2r = model.step(_frame(0.1, seed=1), o1.state, _RefreshFirstTrack(source))
    assert torch.allclose(o2r.boxes[0], o2.boxes[source]) and not torch.allclose(o2.boxes[0], o2.boxes[source])
    assert torch.allclose(o2r.boxes[1:], o2.boxes[1:])  # every other query reports its own box
    kept = o2r.assignment.keep.nonzero().flatten().tolist()
    row = kept.index(0)  # track 0's row in the next state
    assert torch.allclose(o2r.state.boxes[row], o2.boxes[source])
    assert torch.allclose(o2r.state.reference[0, row], o2.references[-1, source].clamp(1e-4, 1 - 1e-4))
    assert o2r.state.ids[row] == o2.state.ids[row]  # the identity stays the track's
    assert o2r.scores[0] == o2.scores[0]


def test_confirmed_scores_and_classes_of_the_assignment_are_the_reported_ones(model):
    model.eval()
    plain = Lifecycle(TrackingConfig(birth_score=0.0, miss_score=0.0, report_score=0.0))

    class _Confirm:
        def assign(self, candidates, gt):
            a = plain.assign(candidates, gt)
            return replace(a, scores=torch.full_like(candidates.scores, 0.75),
                           labels=torch.full_like(candidates.labels, 1))

    with torch.no_grad():
        o1 = model.step(_frame(0.0), model.initial_state(), plain)
        o2 = model.step(_frame(0.1, seed=1), o1.state, _Confirm())
    assert torch.allclose(o2.scores, torch.full_like(o2.scores, 0.75))
    assert torch.allclose(o2.state.scores, torch.full_like(o2.state.scores, 0.75))
    assert (o2.labels == 1).all() and (o2.state.labels == 1).all()



def test_filtered_velocities_are_reported_and_carried(model):
    model.eval()
    plain = Lifecycle(TrackingConfig(birth_score=0.0, miss_score=0.0, report_score=0.0))
    seen = {}

    class _Spy:  # the lifecycle with a velocity gain, recording what it was given
        def assign(self, candidates, gt):
            seen["candidates"] = candidates
            return Lifecycle(TrackingConfig(birth_score=0.0, miss_score=0.0, report_score=0.0,
                                            velocity_gain=1.0)).assign(candidates, gt)

    with torch.no_grad():
        o1 = model.step(_frame(0.0), model.initial_state(), plain)
        o2 = model.step(_frame(0.1, seed=1), o1.state, _Spy())
    c = seen["candidates"]
    t = len(o1.state)
    assert c.dt == pytest.approx(0.1) and c.prior_boxes.shape == (t, 9)
    measured = (o2.boxes[:t, :2] - c.prior_boxes[:, :2]) / 0.1
    measured = measured * (40.0 / measured.norm(dim=-1, keepdim=True).clamp_min(40.0))
    assert torch.allclose(o2.boxes[:t, 7:9], measured, atol=1e-4)  # gain 1: the measured motion
    assert torch.allclose(o2.boxes[t:, 7:9], c.boxes[t:, 7:9])  # detect queries keep the head's
    kept = o2.assignment.keep.nonzero().flatten().tolist()
    rows = [kept.index(i) for i in range(t) if i in kept]
    assert torch.allclose(o2.state.boxes[rows, 7:9], o2.boxes[[kept[r] for r in rows], 7:9])

def test_bf16_autocast_runs(model):
    torch.manual_seed(0)
    m = LETVIC(model.cfg, bf16=True)
    m.load_state_dict(model.state_dict())
    m.eval()
    with torch.no_grad():
        out = m.step(_frame(0.0), m.initial_state(), Lifecycle(m.cfg.tracking))
    assert out.class_logits.dtype == torch.float32 and torch.isfinite(out.class_logits).all()
    assert out.state.content.dtype == torch.float32


def test_matcher_requires_gt(model):
    model.train()
    frame = _frame(0.0)
    inputs = model.prepare(frame, model.initial_state(), with_gt=False)
    with pytest.raises(ValueError, match="ground truth"):
        model.step(inputs, model.initial_state(), ClipMatcher(model.cfg.loss, model.cfg.num_classes))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_runs_on_cuda(model):
    m = LETVIC(model.cfg).cuda().eval()
    with torch.no_grad():
        out = m.step(_frame(0.0), m.initial_state(), Lifecycle(m.cfg.tracking))
    assert out.class_logits.is_cuda and out.state.content.is_cuda


def test_both_sides_share_one_trunk_batch_in_training(model):
    """Training normalises both canvases with one set of BatchNorm statistics (what the running
    statistics hold at inference); at inference the batched trunk equals one trunk call per side."""
    inputs = model.prepare(_frame(), model.initial_state())
    model.eval()
    with torch.no_grad():
        sides = model.side_features(inputs)
        veh = model.trunk(model.vehicle_pillars([inputs.vehicle_points]))
        inf = model.trunk(model.infrastructure_pillars([inputs.infrastructure_points]))
    for got, want in zip(sides[0].levels, veh):
        torch.testing.assert_close(got, want)
    for got, want in zip(sides[1].levels, inf):
        torch.testing.assert_close(got, want)
    model.train()
    seen = []
    hook = model.trunk.register_forward_pre_hook(lambda mod, args: seen.append(args[0].shape[0]))
    try:
        with torch.no_grad():
            model.side_features(inputs)
    finally:
        hook.remove()
        model.eval()
    assert seen == [2]


def test_class_votes_are_carried_by_the_tracks_and_decide_their_class(model):
    model.eval()
    lc = Lifecycle(TrackingConfig(birth_score=0.0, miss_score=0.0, report_score=0.0, class_vote_decay=0.9))
    with torch.no_grad():
        o1 = model.step(_frame(0.0), model.initial_state(), lc)
        assert o1.state.class_votes.shape == (len(o1.state), len(model.cfg.classes))
        o2 = model.step(_frame(0.1, seed=1), o1.state, lc)
    t = len(o1.state)
    probs = torch.sigmoid(o2.class_logits[-1])
    expected = probs.clone()
    expected[:t] += 0.9 * o1.state.class_votes
    assert torch.allclose(o2.assignment.class_votes, expected, atol=1e-5)
    assert torch.equal(o2.labels, expected.argmax(-1))
    kept = o2.assignment.keep.nonzero().flatten()
    assert torch.allclose(o2.state.class_votes, expected[kept], atol=1e-5)
