import torch

from letvic.models.heads import PRIOR_PROB, BoxHead, ClassHead, DetectionHeads


def test_shapes_and_prior():
    h = ClassHead(16, 4)
    x = torch.randn(2, 7, 16)
    assert h(x).shape == (2, 7, 4)
    assert torch.allclose(torch.sigmoid(h.out.bias), torch.full((4,), PRIOR_PROB), atol=1e-6)
    assert BoxHead(16)(x).shape == (2, 7, 10)


def test_one_unshared_pair_per_layer():
    heads = DetectionHeads(16, 3, num_layers=4)
    assert len(heads) == 4 and len(heads.box) == 4
    assert heads.cls[0].out.weight.data_ptr() != heads.cls[1].out.weight.data_ptr()
    n_cls = sum(p.numel() for p in heads.cls[0].parameters())
    # 2 x (Linear 16x16 + LN) + Linear 16->3
    assert n_cls == 2 * (16 * 16 + 16 + 32) + 16 * 3 + 3
