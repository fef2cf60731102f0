import math

import numpy as np
import torch

from letvic.geometry.transforms import make_transform, rotation_z
from letvic.models.config import DecoderConfig, TrackingConfig, tiny
from letvic.models.decoder import metric_to_normalized, normalized_to_metric
from letvic.models.query_interaction import QueryInteraction, advance_tracks, bev_iou
from letvic.models.track_state import IdentityAssignment, QueryCandidates, TrackState

C = 16


def _cands(n, is_track, scores):
    return QueryCandidates(is_track=torch.tensor(is_track), ids=torch.full((n,), -1),
                           miss_counts=torch.zeros(n, dtype=torch.long), class_logits=torch.zeros(1, n, 2),
                           box_codes=torch.zeros(1, n, 10), scores=torch.tensor(scores),
                           labels=torch.zeros(n, dtype=torch.long), boxes=torch.zeros(n, 9), next_id=5)


def _assignment(ids, keep, iou=None):
    n = len(ids)
    return IdentityAssignment(ids=torch.tensor(ids), keep=torch.tensor(keep), miss_counts=torch.zeros(n, dtype=torch.long),
                              report=torch.tensor(keep), next_id=5, iou=None if iou is None else torch.tensor(iou))


def _qim(memory=False, **tracking):
    torch.manual_seed(0)
    dec = DecoderConfig(num_heads=2, dropout=0.0, memory_bank=memory, memory_bank_len=3)
    return QueryInteraction(C, dec, TrackingConfig(**tracking))


def test_inference_keeps_exactly_the_assigned_tracks_and_updates_them():
    qim = _qim().eval()
    n = 4
    hidden, pos, ref = torch.randn(1, n, C), torch.randn(1, n, C), torch.rand(1, n, 3)
    st = qim(hidden, pos, ref, _cands(n, [True, False, False, False], [0.9, 0.8, 0.1, 0.5]),
             _assignment([3, 5, -1, -1], [True, True, False, False]))
    assert isinstance(st, TrackState) and len(st) == 2
    assert st.ids.tolist() == [3, 5] and st.next_id == 5
    assert torch.allclose(st.reference, ref[:, :2])
    assert st.content.shape == (1, 2, C) and not torch.allclose(st.content, hidden[:, :2])
    assert not torch.allclose(st.pos, pos[:, :2])


def test_training_iou_filter_and_false_positive_insertion():
    qim = _qim(train_drop_prob=0.0, train_fp_ratio=1.0).train()
    n = 5
    cands = _cands(n, [False] * 5, [0.9, 0.8, 0.7, 0.95, 0.1])
    a = _assignment([1, 2, -1, -1, -1], [True, True, False, False, False], iou=[0.9, 0.3, 0.0, 0.0, 0.0])
    keep = qim.select(cands, a)
    # query 1 dropped (IoU 0.3), one FP = highest-scoring unassigned (query 3)
    assert keep.tolist() == [True, False, False, True, False]
    st = qim(torch.randn(1, n, C), torch.randn(1, n, C), torch.rand(1, n, 3), cands, a)
    assert st.ids.tolist() == [1, -1]


def test_training_random_drop_rate():
    qim = _qim(train_drop_prob=0.5, train_fp_ratio=0.0).train()
    n = 2000
    cands = _cands(n, [False] * n, [0.5] * n)
    a = _assignment(list(range(n)), [True] * n, iou=[0.9] * n)
    kept = int(qim.select(cands, a).sum())
    assert 800 < kept < 1200


def test_no_tracks_and_memory_bank():
    qim = _qim(memory=True).eval()
    n = 3
    cands = _cands(n, [True, False, False], [0.9, 0.2, 0.9])
    mem = torch.randn(1, n, 3, C)
    empty = torch.ones(n, 3, dtype=torch.bool)
    empty[0, 1:] = False
    st = qim(torch.randn(1, n, C), torch.randn(1, n, C), torch.rand(1, n, 3), cands,
             _assignment([0, -1, 6], [True, False, True]), mem, empty)
    assert st.memory.shape == (1, 2, 3, C) and st.memory_mask.shape == (2, 3)
    assert st.memory_mask[:, -1].tolist() == [False, False]  # the current content was pushed
    assert st.memory_mask[1].tolist() == [True, True, False]
    assert torch.isfinite(st.content).all()
    none = qim(torch.randn(1, n, C), torch.randn(1, n, C), torch.rand(1, n, 3), cands,
               _assignment([-1] * 3, [False] * 3), mem, empty)
    assert len(none) == 0 and none.memory.shape == (1, 0, 3, C)


def test_advance_moves_by_velocity_and_ego_motion():
    grid = tiny().encoder.grid
    xyz = torch.tensor([[[10.0, 0.0, 0.0]]])
    boxes = torch.zeros(1, 9)
    boxes[0, :3] = xyz[0, 0]
    boxes[0, 7:9] = torch.tensor([5.0, 0.0])
    s = TrackState(content=torch.zeros(1, 1, C), pos=torch.zeros(1, 1, C), reference=metric_to_normalized(xyz, grid),
                   ids=torch.tensor([0]), scores=torch.ones(1), miss_counts=torch.zeros(1, dtype=torch.long),
                   labels=torch.zeros(1, dtype=torch.long), boxes=boxes)
    moved = advance_tracks(s, 0.2, None, grid)
    assert torch.allclose(normalized_to_metric(moved.reference, grid), torch.tensor([[[11.0, 0.0, 0.0]]]), atol=1e-4)
    # ego moved forward 3 m and turned left 90 degrees: a point ahead at x=11 is now at (0, -8) -> see T
    T_prev_from_curr = make_transform(rotation_z(math.pi / 2), [3.0, 0.0, 0.0])
    T_curr_from_prev = torch.as_tensor(np.linalg.inv(T_prev_from_curr), dtype=torch.float32)[None]
    moved = advance_tracks(s, 0.2, T_curr_from_prev, grid)
    got = normalized_to_metric(moved.reference, grid)[0, 0]
    assert torch.allclose(got, torch.tensor([0.0, -8.0, 0.0]), atol=1e-3)
    assert torch.allclose(moved.boxes[0, 7:9], torch.tensor([0.0, -5.0]), atol=1e-5)
    assert abs(float(moved.boxes[0, 6]) + math.pi / 2) < 1e-5


def test_bev_iou_rotated():
    a = torch.tensor([[0.0, 0, 0, 4, 2, 1, 0, 0, 0]])
    assert torch.allclose(bev_iou(a, a), torch.ones(1))
    b = a.clone()
    b[0, 0] = 2.0  # half overlap along the length
    assert torch.allclose(bev_iou(a, b), torch.tensor([4.0 / 12.0]), atol=1e-6)
    c = a.clone()
    c[0, 6] = math.pi / 2  # rotated 90 degrees: a 2 x 2 square in common
    assert torch.allclose(bev_iou(a, c), torch.tensor([4.0 / 12.0]), atol=1e-6)
    # a diagonal heading and a tiny error: still a near-perfect overlap (nearest-axis IoU gives ~0.27)
    d, e = a.clone(), a.clone()
    d[0, 6], e[0, 6] = math.pi / 4 - 1e-3, math.pi / 4 + 1e-3
    assert bev_iou(d, e)[0] > 0.98
    assert bev_iou(a[:0], a[:0]).shape == (0,)
