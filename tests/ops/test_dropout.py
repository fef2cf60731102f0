"""letvic.ops.dropout: the CPU mask's statistics, the scaling, the gradient, the seeding and the fallbacks."""

import math

import pytest
import torch
import torch.nn.functional as F

from letvic.ops.dropout import MIN_ELEMENTS, Dropout, drop_probability, dropout, keep_mask


@pytest.mark.parametrize("p", [0.1, 0.5, 0.9])
def test_keep_rate_matches_p_in_every_lane(p):
    torch.manual_seed(0)
    n = 400_000
    mask = keep_mask((n,), p)
    assert mask.dtype == torch.bool and mask.shape == (n,)
    q = drop_probability(p)
    assert abs(q - p) <= 2 ** -16
    sd = math.sqrt(q * (1 - q) / (n / 4))  # per lane: n / 4 draws
    lanes = (~mask).view(-1, 4).float().mean(0)
    assert torch.all((lanes - q).abs() < 6 * sd), lanes  # 6 sigma: a wrong lane threshold is off by far more


def test_mask_of_any_shape_and_size():
    for shape in [(1,), (3,), (5, 7), (2, 3, 5, 7)]:
        assert keep_mask(shape, 0.3).shape == shape


def test_expectation_and_gradient():
    torch.manual_seed(1)
    x = torch.ones(200, 500, requires_grad=True)
    y = dropout(x, 0.1)
    scale = 1.0 / (1.0 - drop_probability(0.1))
    kept = y != 0
    assert torch.allclose(y[kept], torch.full_like(y[kept], scale))
    assert abs(y.mean().item() - 1.0) < 0.01  # 1e5 elements: sd of the mean about 0.001
    y.sum().backward()
    assert torch.equal(x.grad, kept.float() * scale)


def test_seeded_like_torch_dropout():
    x = torch.randn(4, 100, 64)
    torch.manual_seed(3)
    a = dropout(x, 0.1)
    torch.manual_seed(3)
    b = dropout(x, 0.1)
    c = dropout(x, 0.1)
    assert torch.equal(a, b) and not torch.equal(b, c)


def test_eval_zero_and_small_tensors():
    x = torch.randn(8, MIN_ELEMENTS // 8 + 1)
    assert dropout(x, 0.1, training=False) is x
    assert dropout(x, 0.0) is x
    assert torch.equal(dropout(x, 1.0), torch.zeros_like(x))
    small = torch.randn(10, 10)
    torch.manual_seed(4)
    got = dropout(small, 0.5)
    torch.manual_seed(4)
    assert torch.equal(got, F.dropout(small, 0.5, True))  # below MIN_ELEMENTS: torch's own


def test_p_the_grid_rounds_to_0_or_1_is_torch_dropout():
    x = torch.randn(8, MIN_ELEMENTS)
    for p in (1e-6, 1.0 - 1e-6):  # 0 or 1 on the 2^-15 grid: no division by zero, no dropout silently off
        assert drop_probability(p) in (0.0, 1.0)
        torch.manual_seed(6)
        got = dropout(x, p)
        torch.manual_seed(6)
        assert torch.equal(got, F.dropout(x, p, True))


def test_module_is_a_drop_in():
    m = Dropout(0.1)
    assert dict(m.state_dict()) == {} and "p=0.1" in repr(m)
    x = torch.randn(2, 1600, 64)
    assert m.eval()(x) is x
    assert (m.train()(x) == 0).any()
    with pytest.raises(ValueError, match="probability"):
        Dropout(1.5)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_uses_torch_dropout():
    x = torch.randn(4, 1600, 64, device="cuda")
    y = dropout(x, 0.1)
    assert y.device.type == "cuda" and abs((y == 0).float().mean().item() - 0.1) < 0.01
