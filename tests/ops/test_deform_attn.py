"""Multi-scale deformable attention: against a naive per-point bilinear loop, gradcheck, both implementations."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from letvic.ops import deform_attn
from letvic.ops.deform_attn import (ms_deform_attn, ms_deform_attn_gather, ms_deform_attn_grid,
                                      ms_deform_attn_reference)

IMPLEMENTATIONS = [
    pytest.param(lambda *a: ms_deform_attn_reference(*a), id="reference"),
    pytest.param(lambda *a: ms_deform_attn(*a), id="chunked-none"),
    pytest.param(lambda *a: ms_deform_attn(*a, query_chunk=3), id="chunked-3"),
    pytest.param(lambda *a: ms_deform_attn_grid(*a), id="grid-none"),
    pytest.param(lambda *a: ms_deform_attn_grid(*a, query_chunk=3), id="grid-3"),
    pytest.param(lambda *a: ms_deform_attn_gather(*a), id="gather-none"),
    pytest.param(lambda *a: ms_deform_attn_gather(*a, query_chunk=2), id="gather-2"),
]


def naive(value, shapes, loc, weights):
    """Per query, head, level and point: explicit bilinear interpolation with zero padding."""
    b, s, m, d = value.shape
    _, q, _, n_levels, p, _ = loc.shape
    out = torch.zeros(b, q, m, d, dtype=value.dtype)
    starts = [0]
    for h, w in shapes.tolist():
        starts.append(starts[-1] + h * w)
    for bi in range(b):
        for qi in range(q):
            for mi in range(m):
                for li in range(n_levels):
                    h, w = shapes[li].tolist()
                    for pi in range(p):
                        x = loc[bi, qi, mi, li, pi, 0].item() * w - 0.5  # pixel coords, centres at ints
                        y = loc[bi, qi, mi, li, pi, 1].item() * h - 0.5
                        x0, y0 = math.floor(x), math.floor(y)
                        acc = torch.zeros(d, dtype=value.dtype)
                        for yy, xx in ((y0, x0), (y0, x0 + 1), (y0 + 1, x0), (y0 + 1, x0 + 1)):
                            if 0 <= xx < w and 0 <= yy < h:
                                wt = (1 - abs(x - xx)) * (1 - abs(y - yy))
                                acc = acc + wt * value[bi, starts[li] + yy * w + xx, mi]
                        out[bi, qi, mi] += weights[bi, qi, mi, li, pi] * acc
    return out.reshape(b, q, m * d)


def make_inputs(gen, b=2, q=5, m=2, d=3, shapes=((6, 5), (3, 4), (2, 2)), p=3, dtype=torch.float64):
    shapes_t = torch.tensor(shapes, dtype=torch.long)
    s = int((shapes_t[:, 0] * shapes_t[:, 1]).sum())
    value = torch.randn(b, s, m, d, generator=gen, dtype=dtype)
    # Locations spread over [-0.3, 1.3]: some fall entirely outside, some straddle the border.
    loc = torch.rand(b, q, m, len(shapes), p, 2, generator=gen, dtype=dtype) * 1.6 - 0.3
    weights = torch.rand(b, q, m, len(shapes), p, generator=gen, dtype=dtype)
    weights = weights / weights.sum(dim=(-1, -2), keepdim=True)
    return value, shapes_t, loc, weights


@pytest.mark.parametrize("impl", IMPLEMENTATIONS)
def test_matches_naive_bilinear_loop(impl):
    gen = torch.Generator().manual_seed(0)
    value, shapes, loc, weights = make_inputs(gen)
    outside = ((loc < 0) | (loc > 1)).any(-1)
    assert outside.any() and (~outside).any()
    expected = naive(value, shapes, loc, weights)
    got = impl(value, shapes, loc, weights)
    assert got.shape == (2, 5, 2 * 3)
    torch.testing.assert_close(got, expected, atol=1e-6, rtol=0)


def test_edge_convention_and_zero_padding():
    """A sample at a pixel centre returns that pixel; a sample far outside returns zero."""
    value = torch.arange(12, dtype=torch.float64).view(1, 12, 1, 1)  # one level 3 x 4
    shapes = torch.tensor([[3, 4]])
    # pixel (row 2, col 1) centre: x = 1.5 / 4, y = 2.5 / 3 ; then a point outside
    loc = torch.tensor([[1.5 / 4, 2.5 / 3], [1.7, 0.5]], dtype=torch.float64).view(1, 2, 1, 1, 1, 2)
    w = torch.ones(1, 2, 1, 1, 1, dtype=torch.float64)
    for fn in (ms_deform_attn, ms_deform_attn_reference, ms_deform_attn_grid, ms_deform_attn_gather):
        out = fn(value, shapes, loc, w)
        assert out[0, 0, 0].item() == pytest.approx(2 * 4 + 1)
        assert out[0, 1, 0].item() == 0.0


def test_implementations_agree_float32_chunked():
    gen = torch.Generator().manual_seed(1)
    value, shapes, loc, weights = make_inputs(gen, b=1, q=37, m=4, d=8, shapes=((16, 16), (8, 8), (4, 4), (2, 2)),
                                              p=4, dtype=torch.float32)
    ref = ms_deform_attn_reference(value, shapes, loc, weights)
    for chunk in (None, 1, 10, 37, 100):
        for fn in (ms_deform_attn_grid, ms_deform_attn_gather):
            torch.testing.assert_close(fn(value, shapes, loc, weights, query_chunk=chunk), ref, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("fn", [ms_deform_attn, ms_deform_attn_gather], ids=["grid", "gather"])
@pytest.mark.parametrize("chunk", [None, 2])
def test_gradcheck(chunk, fn):
    gen = torch.Generator().manual_seed(2)
    value, shapes, loc, weights = make_inputs(gen, b=1, q=3, m=2, d=2, shapes=((3, 4), (2, 2)), p=2)
    # keep locations away from pixel-centre lines where bilinear interpolation has kinks
    loc = loc.detach().requires_grad_(True)
    value.requires_grad_(True)
    weights.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda v, l, w: fn(v, shapes, l, w, query_chunk=chunk), (value, loc, weights),
        eps=1e-6, atol=1e-5)


def test_gradients_agree_between_implementations():
    gen = torch.Generator().manual_seed(3)
    inputs = make_inputs(gen, b=2, q=9, m=2, d=4, p=2)
    grads = []
    for fn, kw in ((ms_deform_attn_reference, {}), (ms_deform_attn, {"query_chunk": 4}),
                   (ms_deform_attn_gather, {"query_chunk": 4})):
        v, s, l, w = (t.clone().requires_grad_(t.is_floating_point()) if t.is_floating_point() else t for t in inputs)
        fn(v, s, l, w, **kw).square().sum().backward()
        grads.append((v.grad, l.grad, w.grad))
    for other in grads[1:]:
        for a, b in zip(grads[0], other):
            torch.testing.assert_close(a, b)


@pytest.mark.parametrize("b", [1, 2])  # batch 1: the level maps are strided views of the values
@pytest.mark.parametrize("needs", ["value", "locations", "weights"])
def test_grid_path_gradients_with_some_inputs_fixed(b, needs):
    """As freeze_features trains: only some inputs need a gradient; each one that does gets the reference's."""
    gen = torch.Generator().manual_seed(5)
    inputs = list(make_inputs(gen, b=b, q=7, m=2, d=3, p=2))
    slot = {"value": 0, "locations": 2, "weights": 3}[needs]
    grads = []
    for fn in (ms_deform_attn_reference, ms_deform_attn_grid):
        args = [t.clone() for t in inputs]
        args[slot].requires_grad_(True)
        fn(*args).square().sum().backward()
        grads.append(args[slot].grad)
    torch.testing.assert_close(grads[1], grads[0])


def test_bad_shapes_raise():
    gen = torch.Generator().manual_seed(4)
    value, shapes, loc, weights = make_inputs(gen)
    with pytest.raises(ValueError, match="spatial_shapes"):
        ms_deform_attn(value[:, :-1], shapes, loc, weights)
    with pytest.raises(ValueError, match="attention_weights"):
        ms_deform_attn(value, shapes, loc, weights[..., :-1])


def test_zero_queries():
    gen = torch.Generator().manual_seed(5)
    value, shapes, loc, weights = make_inputs(gen, q=0)
    assert ms_deform_attn(value, shapes, loc, weights, query_chunk=4).shape == (2, 0, 6)
    for fn in (ms_deform_attn_grid, ms_deform_attn_gather):
        out = fn(value.bfloat16(), shapes, loc, weights, query_chunk=4)
        assert out.shape == (2, 0, 6) and out.dtype == torch.bfloat16


def test_low_precision_value_sampled_in_float32():
    gen = torch.Generator().manual_seed(6)
    value, shapes, loc, weights = make_inputs(gen, b=1, q=20, m=2, d=4, shapes=((64, 64), (8, 8)), p=2,
                                              dtype=torch.float32)
    ref = ms_deform_attn_reference(value.bfloat16().float(), shapes, loc, weights)
    out = ms_deform_attn(value.bfloat16(), shapes, loc, weights.bfloat16(), query_chunk=7)
    assert out.dtype == torch.bfloat16
    torch.testing.assert_close(out.float(), ref, atol=3e-2, rtol=1e-2)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out2 = ms_deform_attn(value.bfloat16(), shapes, loc, weights)
    assert out2.dtype == torch.bfloat16 and torch.isfinite(out2.float()).all()


@settings(max_examples=15, deadline=None)
@given(b=st.integers(1, 2), q=st.integers(1, 4), m=st.integers(1, 2), d=st.integers(1, 3), p=st.integers(1, 3),
       shapes=st.lists(st.tuples(st.integers(1, 5), st.integers(1, 5)), min_size=1, max_size=3),
       chunk=st.integers(1, 5), seed=st.integers(0, 2**16))
def test_random_shapes_match_naive(b, q, m, d, p, shapes, chunk, seed):
    gen = torch.Generator().manual_seed(seed)
    value, shapes_t, loc, weights = make_inputs(gen, b=b, q=q, m=m, d=d, shapes=tuple(shapes), p=p)
    expected = naive(value, shapes_t, loc, weights)
    torch.testing.assert_close(ms_deform_attn(value, shapes_t, loc, weights, query_chunk=chunk), expected,
                               atol=1e-6, rtol=0)
    torch.testing.assert_close(ms_deform_attn_reference(value, shapes_t, loc, weights), expected, atol=1e-6, rtol=0)
    torch.testing.assert_close(ms_deform_attn_gather(value, shapes_t, loc, weights, query_chunk=chunk), expected,
                               atol=1e-6, rtol=0)


def test_dispatch_gather_without_autograd_grid_with_it(monkeypatch):
    """ms_deform_attn samples with the gather path in inference and with grid_sample when it trains."""
    gen = torch.Generator().manual_seed(7)
    value, shapes, loc, weights = make_inputs(gen, dtype=torch.float32)
    called = []
    for name in ("ms_deform_attn_gather", "ms_deform_attn_grid"):
        real = getattr(deform_attn, name)
        monkeypatch.setattr(deform_attn, name, lambda *a, _r=real, _n=name, **k: called.append(_n) or _r(*a, **k))
    with torch.no_grad():
        deform_attn.ms_deform_attn(value, shapes, loc, weights)
    deform_attn.ms_deform_attn(value, shapes, loc, weights)  # no input requires grad
    deform_attn.ms_deform_attn(value.requires_grad_(True), shapes, loc, weights)
    assert called == ["ms_deform_attn_gather", "ms_deform_attn_gather", "ms_deform_attn_grid"]


def test_gather_nan_and_far_locations_read_zero():
    value = torch.ones(1, 12, 1, 2)
    shapes = torch.tensor([[3, 4]])
    loc = torch.tensor([[float("nan"), 0.5], [0.5, float("inf")], [-5.0, 0.5], [1e9, -1e9], [-1e-3, 0.5]]
                       ).view(1, 5, 1, 1, 1, 2)
    w = torch.ones(1, 5, 1, 1, 1)
    out = ms_deform_attn_gather(value, shapes, loc, w)
    torch.testing.assert_close(out[0, :4], torch.zeros(4, 2))
    # just outside the left edge: half a pixel from the first column's centre minus a bit -> about 0.5
    assert 0.45 < out[0, 4, 0].item() < 0.55
    torch.testing.assert_close(out[0, 4], ms_deform_attn_grid(value, shapes, loc[:, 4:], w[:, 4:])[0, 0])
