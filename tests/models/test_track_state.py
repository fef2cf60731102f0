import pytest
import torch

from letvic.models.track_state import TrackState


def _state(t=3, c=8, mem=0):
    s = TrackState.empty(c, memory_len=mem)
    assert len(s) == 0
    return TrackState(
        content=torch.randn(1, t, c), pos=torch.randn(1, t, c), reference=torch.rand(1, t, 3),
        ids=torch.arange(t), scores=torch.rand(t), miss_counts=torch.zeros(t, dtype=torch.long),
        labels=torch.zeros(t, dtype=torch.long), boxes=torch.randn(t, 9),
        memory=torch.randn(1, t, mem, c) if mem else None,
        memory_mask=torch.zeros(t, mem, dtype=torch.bool) if mem else None, next_id=t)


def test_select_and_detach():
    s = _state(mem=2)
    sub = s.select(torch.tensor([True, False, True]))
    assert len(sub) == 2 and sub.ids.tolist() == [0, 2] and sub.memory.shape == (1, 2, 2, 8)
    assert sub.next_id == 3
    x = torch.randn(1, 3, 8, requires_grad=True)
    s2 = TrackState(content=x * 2, pos=s.pos, reference=s.reference, ids=s.ids, scores=s.scores,
                    miss_counts=s.miss_counts, labels=s.labels, boxes=s.boxes)
    assert s2.content.requires_grad and not s2.detach().content.requires_grad


def test_shape_validation():
    s = _state()
    with pytest.raises(ValueError, match="ids"):
        TrackState(content=s.content, pos=s.pos, reference=s.reference, ids=torch.arange(2), scores=s.scores,
                   miss_counts=s.miss_counts, labels=s.labels, boxes=s.boxes)
    with pytest.raises(ValueError, match="memory"):
        TrackState(content=s.content, pos=s.pos, reference=s.reference, ids=s.ids, scores=s.scores,
                   miss_counts=s.miss_counts, labels=s.labels, boxes=s.boxes, memory=torch.zeros(1, 3, 2, 8))


def test_empty_with_memory():
    s = TrackState.empty(16, memory_len=4)
    assert s.memory.shape == (1, 0, 4, 16) and s.memory_mask.shape == (0, 4)
