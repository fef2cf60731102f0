import math

import torch

from letvic.models.box_coder import encode
from letvic.models.config import LossConfig
from letvic.models.criterion import ClipMatcher, focal_match_cost, sigmoid_focal_loss, sum_frame_losses
from letvic.models.inputs import GroundTruth
from letvic.models.track_state import QueryCandidates

K = 2


def _gt(centres, ids, labels=None):
    g = len(centres)
    boxes = torch.zeros(g, 9)
    if g:
        boxes[:, :3] = torch.tensor(centres, dtype=torch.float32)
        boxes[:, 3:6] = torch.tensor([4.0, 2.0, 1.5])
    lab = torch.tensor(labels if labels is not None else [0] * g, dtype=torch.long)
    return GroundTruth(boxes, lab, tuple(ids))


def _cands(box_centres, is_track, ids, logit_true=None, layers=2):
    """Queries with boxes at the given centres (size 4x2x1.5); logits low except where logit_true."""
    n = len(box_centres)
    boxes = torch.zeros(n, 9)
    boxes[:, :3] = torch.tensor(box_centres, dtype=torch.float32)
    boxes[:, 3:6] = torch.tensor([4.0, 2.0, 1.5])
    codes = encode(boxes)[None].repeat(layers, 1, 1)
    logits = torch.full((layers, n, K), -4.0)
    for q in logit_true or []:
        logits[:, q, 0] = 4.0
    probs = torch.sigmoid(logits[-1])
    scores, labels = probs.max(-1)
    return QueryCandidates(is_track=torch.tensor(is_track), ids=torch.tensor(ids),
                           miss_counts=torch.zeros(n, dtype=torch.long), class_logits=logits, box_codes=codes,
                           scores=scores, labels=labels, boxes=boxes, next_id=0)


def test_hungarian_matches_new_queries_to_nearest_gt():
    m = ClipMatcher(LossConfig(), K)
    gt = _gt([[10, 0, 0], [-10, 5, 0]], ["a", "b"])
    c = _cands([[-10, 5.2, 0], [30, 30, 0], [10.1, 0, 0]], [False] * 3, [-1] * 3)
    a = m.assign(c, gt)
    ida, idb = m.identity_of("a"), m.identity_of("b")
    assert a.ids.tolist() == [idb, -1, ida]
    assert a.keep.tolist() == [True, False, True]
    assert a.iou[0] > 0.8 and a.iou[2] > 0.9 and a.iou[1] == 0


def test_track_queries_inherit_ids_and_new_ones_only_get_untracked_gt():
    m = ClipMatcher(LossConfig(), K)
    ida, idb = m.identity_of("a"), m.identity_of("b")
    gt = _gt([[10, 0, 0], [-10, 5, 0]], ["a", "b"])
    # query 0: track of "a" placed FAR from a (still inherits a); query 1: a new query exactly on a;
    # query 2: new query near b -> only b is free for the Hungarian step
    c = _cands([[40, 40, 0], [10, 0, 0], [-10, 5, 0]], [True, False, False], [ida, -1, -1])
    a = m.assign(c, gt)
    assert a.ids.tolist() == [ida, -1, idb]


def test_disappeared_object_is_background():
    m = ClipMatcher(LossConfig(), K)
    ida, idb = m.identity_of("a"), m.identity_of("b")
    gt = _gt([[-10, 5, 0]], ["b"])
    c = _cands([[10, 0, 0], [-10, 5, 0]], [True, True], [ida, idb], logit_true=[0])
    a = m.assign(c, gt)
    assert a.ids.tolist() == [-1, idb]
    assert a.keep.tolist() == [False, True]
    # the confident track of the vanished object is penalised as background
    m2 = ClipMatcher(LossConfig(), K)
    m2.identity_of("a"), m2.identity_of("b")
    c2 = _cands([[10, 0, 0], [-10, 5, 0]], [True, True], [ida, idb], logit_true=[])
    m2.assign(c2, gt)
    assert m.frames[0].cls.sum() > m2.frames[0].cls.sum()


def test_identity_persists_across_frames_of_a_clip_and_resets():
    m = ClipMatcher(LossConfig(), K)
    gt = _gt([[10, 0, 0]], ["obj7"])
    a1 = m.assign(_cands([[10, 0, 0]], [False], [-1]), gt)
    a2 = m.assign(_cands([[10, 0, 0], [0, 0, 0]], [True, False], [int(a1.ids[0]), -1]), gt)
    assert a2.ids.tolist() == [int(a1.ids[0]), -1]
    assert len(m.clip_loss().frames) == 2
    assert a1.loss is m.frames[0] and a2.loss is m.frames[1]
    assert torch.allclose(sum_frame_losses([a1.loss, a2.loss]).total, m.clip_loss().total)
    m.start_clip()
    assert m.frames == []


def test_loss_values_and_normalisation():
    cfg = LossConfig()
    m = ClipMatcher(cfg, K)
    gt = _gt([[10, 0, 0], [-10, 5, 0]], ["a", "b"])
    c = _cands([[11, 0, 0], [-10, 5, 0]], [False, False], [-1, -1], layers=3)
    m.assign(c, gt)
    f = m.frames[0]
    assert f.cls.shape == (3,) and f.box.shape == (3,)
    # L1 = |11 - 10| on cx only, weight 1, box_weight 0.25, 2 GT boxes
    assert torch.allclose(f.box, torch.full((3,), 0.25 * 1.0 / 2))
    onehot = torch.tensor([[1.0, 0.0], [1.0, 0.0]])
    expect = cfg.cls_weight * sigmoid_focal_loss(torch.full((2, 2), -4.0), onehot, 2.0, 0.25).sum() / 2
    assert torch.allclose(f.cls[0], expect)


def test_zero_gt_gives_finite_loss():
    m = ClipMatcher(LossConfig(), K)
    c = _cands([[10, 0, 0], [0, 0, 0]], [False, True], [-1, 3])
    c.box_codes.requires_grad_(True)
    a = m.assign(c, _gt([], []))
    assert a.ids.tolist() == [-1, -1]
    loss = m.clip_loss().total
    assert torch.isfinite(loss)
    loss.backward()


def test_focal_loss_matches_definition():
    x = torch.tensor([0.3, -1.2])
    t = torch.tensor([1.0, 0.0])
    p = torch.sigmoid(x)
    expect = torch.stack([-0.25 * (1 - p[0]) ** 2 * torch.log(p[0]), -0.75 * p[1] ** 2 * torch.log(1 - p[1])])
    assert torch.allclose(sigmoid_focal_loss(x, t, 2.0, 0.25), expect, atol=1e-6)
    cost = focal_match_cost(torch.tensor([[5.0, -5.0]]), torch.tensor([0, 1]), 2.0, 0.25)
    assert cost[0, 0] < 0 < cost[0, 1]
    assert math.isfinite(float(cost.sum()))


def test_objects_without_track_id_are_never_inherited():
    m = ClipMatcher(LossConfig(), K)
    gt = _gt([[10, 0, 0], [-10, 5, 0]], ["", ""])
    a1 = m.assign(_cands([[10, 0, 0], [-10, 5, 0]], [False, False], [-1, -1]), gt)
    assert a1.ids[0] != a1.ids[1] and (a1.ids >= 0).all()
    # next frame: the tracks' identities are not found again, so new queries take both objects
    a2 = m.assign(_cands([[10, 0, 0], [-10, 5, 0], [10, 0, 0], [-10, 5, 0]], [True, True, False, False],
                         a1.ids.tolist() + [-1, -1]), gt)
    assert a2.ids[:2].tolist() == [-1, -1] and (a2.ids[2:] >= 0).all()


def test_iou_cost_and_loss_are_off_by_default_and_favour_overlap():
    from dataclasses import replace

    gt = _gt([[10, 0, 0]], ["a"])
    # two new queries, equally far in L1 (1 m in x vs 0.5 + 0.5 m), but the first overlaps more in BEV
    c = _cands([[11.0, 0, 0], [10.5, 0.5, 0]], [False, False], [-1, -1])
    plain = ClipMatcher(LossConfig(), K).frame_loss(c, gt, torch.tensor([0, -1]))
    with_iou = ClipMatcher(replace(LossConfig(), iou_weight=1.0), K).frame_loss(c, gt, torch.tensor([0, -1]))
    # GIoU of a 4 x 2 box shifted 1 m along its length: 6 / 10 = 0.6 -> loss 0.4 per layer (1 GT)
    torch.testing.assert_close(with_iou.box - plain.box, torch.full((2,), 0.4))
    # matching: query B (1 m along the length, GIoU 0.6) against query A (0.45 m + 0.5 m, GIoU ~0.5, a
    # slightly smaller L1): L1 alone picks A, the GIoU cost picks B
    c = _cands([[10.45, 0.5, 0], [11.0, 0, 0]], [False, False], [-1, -1])
    assert ClipMatcher(LossConfig(), K).match(c, gt).tolist() == [0, -1]
    assert ClipMatcher(replace(LossConfig(), match_iou_cost=1.0), K).match(c, gt).tolist() == [-1, 0]


def test_intermediate_tracked_positives_give_tracked_objects_to_detect_queries_before_the_last_layer():
    from dataclasses import replace

    m = ClipMatcher(replace(LossConfig(), intermediate_tracked_positives=True), K)
    ida = m.identity_of("a")
    gt = _gt([[10, 0, 0], [-10, 5, 0]], ["a", "b"])
    # query 0: the track of "a"; query 1: a detect query on a; query 2: a detect query on b; 3 layers
    c = _cands([[10, 0, 0], [10.2, 0, 0], [-10, 5, 0]], [True, False, False], [ida, -1, -1],
               logit_true=[0, 1, 2], layers=3)
    target = m.match(c, gt)
    assert target.tolist() == [0, -1, 1]  # exclusive: "a" belongs to its track
    inter = m.shared_targets(c, gt, target)
    assert inter.tolist() == [0, 0, 1]  # before the last layer the detect query on "a" is a positive too
    loss = m.frame_loss(c, gt, target, inter)
    plain = ClipMatcher(LossConfig(), K).frame_loss(c, gt, target)
    # the scores of query 1 are high (logit 4): a positive costs far less than a negative in layers 0, 1 ...
    assert torch.all(loss.cls[:2] < plain.cls[:2] - 0.1)
    # ... while the last layer is unchanged
    torch.testing.assert_close(loss.cls[2], plain.cls[2])
    torch.testing.assert_close(loss.box[2], plain.box[2])
    # through assign: on by the flag, off by default
    on = m.assign(c, gt).loss.cls
    m.start_clip()
    off = ClipMatcher(LossConfig(), K)
    off.identity_of("a")
    torch.testing.assert_close(on, loss.cls)
    assert not torch.allclose(off.assign(c, gt).loss.cls, on)


def test_last_layer_tracked_positives_share_tracked_objects_in_the_last_layer_but_not_the_identities():
    from dataclasses import replace

    gt = _gt([[10, 0, 0], [-10, 5, 0]], ["a", "b"])

    def run(**flags):
        m = ClipMatcher(replace(LossConfig(), **flags), K)
        ida = m.identity_of("a")
        c = _cands([[10, 0, 0], [10.2, 0, 0], [-10, 5, 0]], [True, False, False], [ida, -1, -1],
                   logit_true=[0, 1, 2], layers=3)
        return m.assign(c, gt), ida

    plain, ida = run()
    last, _ = run(last_layer_tracked_positives=True)
    both, _ = run(last_layer_tracked_positives=True, intermediate_tracked_positives=True)
    inter, _ = run(intermediate_tracked_positives=True)
    # the detect query on the tracked "a" (logit 4) is a positive in the last layer: its loss falls there ...
    assert float(last.loss.cls[2]) < float(plain.loss.cls[2]) - 0.1
    # ... and only there without the intermediate flag; with both flags every layer shares the object
    torch.testing.assert_close(last.loss.cls[:2], plain.loss.cls[:2])
    torch.testing.assert_close(both.loss.cls[:2], inter.loss.cls[:2])
    torch.testing.assert_close(both.loss.cls[2], last.loss.cls[2])
    # identities still come from the exclusive assignment: the detect query on "a" is not born
    for out in (plain, last, both):
        assert out.ids.tolist() == [ida, -1, out.ids.tolist()[2]] and out.keep.tolist() == [True, False, True]
