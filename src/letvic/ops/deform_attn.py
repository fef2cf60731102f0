"""Multi-scale deformable attention (Deformable-DETR's sampling-and-weighting core) in pure PyTorch.

Every query samples, per head ``m`` and feature level ``l``, ``P`` points of that level's value map by
bilinear interpolation and returns their weighted sum; the heads are concatenated. No learned
parameters live here (offset / weight prediction and the projections belong to the attention
modules); this file owns only the numerics.

Conventions (shared by both implementations):

- ``value`` (B, S, M, D): per-head values of all levels, flattened level after level, each level
  row-major (index ``r * W_l + c``), ``S = sum_l H_l * W_l``.
- ``spatial_shapes`` (L, 2) long: (H_l, W_l) of each level, in the order of ``value``.
- ``sampling_locations`` (B, Q, M, L, P, 2): normalised (x, y), x along columns, y along rows;
  0 and 1 are the OUTER EDGES of the map (``grid_sample(align_corners=False)``): pixel centre ``c``
  sits at ``(c + 0.5) / W_l``. Samples outside the map read zeros (zero padding).
- ``attention_weights`` (B, Q, M, L, P): used as given (normalise them before the call).
- Result (B, Q, M * D), head-major: channels ``m * D : (m + 1) * D`` are head ``m``.

Three implementations with one signature:

- :func:`ms_deform_attn_reference`: samples every level for every query, stacks them and weights the
  stack. Simple, but it materialises ``B * M * D * Q * L * P`` values several times (about 8 GB for
  one paper-size VIC cross-attention call).
- :func:`ms_deform_attn_gather`: the bilinear corners of every sample become rows of one table (all
  levels, each padded with zeros: 1 row / column before, 2 after), and one ``embedding_bag`` call sums
  each (query, head)'s ``L * P * 4`` rows weighted by attention weight x bilinear weight, without
  materialising the samples. On CPU its forward is about 3x faster than ``grid_sample`` + weighting
  (``benchmarks/bench_deform_attn.py``); its backward (``embedding_bag``'s sort-based dense gradient)
  is slower, so it serves inference.
- :func:`ms_deform_attn_grid`: samples level by level with ``grid_sample`` and processes queries in
  chunks, so its temporaries are ``B * M * D * query_chunk * P``. With autograd on, each chunk is
  recomputed in the backward pass (activation checkpointing), so training memory stays bounded too.

:func:`ms_deform_attn` (the one to call) runs the gather path on CPU without autograd and the grid path
otherwise (training, and CUDA, where ``grid_sample`` is one fused kernel). float16 / bfloat16 inputs
(autocast) are sampled in float32 by both (sub-pixel positions on a 256-cell map need more than
bfloat16's 8 mantissa bits) and the result is returned in the value's dtype.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torch.utils.checkpoint import checkpoint


def _check_shapes(value: Tensor, spatial_shapes: Tensor, sampling_locations: Tensor,
                  attention_weights: Tensor) -> None:
    if value.dim() != 4:
        raise ValueError(f"value must be (B, S, M, D), got shape {tuple(value.shape)}")
    if spatial_shapes.dim() != 2 or spatial_shapes.shape[1] != 2:
        raise ValueError(f"spatial_shapes must be (L, 2), got shape {tuple(spatial_shapes.shape)}")
    b, s, m, _ = value.shape
    n_levels = spatial_shapes.shape[0]
    if int((spatial_shapes[:, 0] * spatial_shapes[:, 1]).sum()) != s:
        raise ValueError(f"value has S={s} positions but spatial_shapes {spatial_shapes.tolist()} sum to "
                         f"{int((spatial_shapes[:, 0] * spatial_shapes[:, 1]).sum())}")
    if (sampling_locations.dim() != 6 or sampling_locations.shape[0] != b or sampling_locations.shape[2] != m
            or sampling_locations.shape[3] != n_levels or sampling_locations.shape[5] != 2):
        raise ValueError(f"sampling_locations must be (B={b}, Q, M={m}, L={n_levels}, P, 2), "
                         f"got shape {tuple(sampling_locations.shape)}")
    if tuple(attention_weights.shape) != tuple(sampling_locations.shape[:5]):
        raise ValueError(f"attention_weights must be {tuple(sampling_locations.shape[:5])} (B, Q, M, L, P), "
                         f"got shape {tuple(attention_weights.shape)}")


def _level_maps(value: Tensor, spatial_shapes: Tensor) -> list[Tensor]:
    """(B, S, M, D) -> per level (B * M, D, H_l, W_l); for B = 1 a strided view of ``value`` (no copy:
    ``grid_sample`` reads it as fast as a contiguous map, docs/training.md "Throughput", session 19)."""
    b, _, m, d = value.shape
    sizes = [int(h) * int(w) for h, w in spatial_shapes.tolist()]
    maps = []
    for v, (h, w) in zip(value.split(sizes, dim=1), spatial_shapes.tolist()):
        maps.append(v.permute(0, 2, 3, 1).reshape(b * m, d, int(h), int(w)))
    return maps


def _grid(locations: Tensor, dtype: torch.dtype) -> Tensor:
    """(B, Q, M, P, 2) in [0, 1] -> (B * M, Q, P, 2) in grid_sample's [-1, 1]."""
    b, q, m, p, _ = locations.shape
    return (2.0 * locations.to(dtype) - 1.0).permute(0, 2, 1, 3, 4).reshape(b * m, q, p, 2)


def _sample(level_map: Tensor, grid: Tensor) -> Tensor:
    """(N, D, H, W) sampled at (N, Q, P, 2) -> (N, D, Q, P), bilinear, zero padding, edge convention."""
    return F.grid_sample(level_map, grid, mode="bilinear", padding_mode="zeros", align_corners=False)


def ms_deform_attn_reference(value: Tensor, spatial_shapes: Tensor, sampling_locations: Tensor,
                             attention_weights: Tensor, query_chunk: int | None = None) -> Tensor:
    """Straightforward stack-then-weight multi-scale deformable attention (see the module docstring).

    Args:
        value: (B, S, M, D).
        spatial_shapes: (L, 2) long, (H_l, W_l).
        sampling_locations: (B, Q, M, L, P, 2) normalised (x, y).
        attention_weights: (B, Q, M, L, P).
        query_chunk: ignored (kept for a common signature).

    Returns:
        (B, Q, M * D).
    """
    _check_shapes(value, spatial_shapes, sampling_locations, attention_weights)
    b, _, m, d = value.shape
    _, q, _, n_levels, p, _ = sampling_locations.shape
    sampled = []
    for lvl, level_map in enumerate(_level_maps(value, spatial_shapes)):
        sampled.append(_sample(level_map, _grid(sampling_locations[:, :, :, lvl], value.dtype)))
    stacked = torch.stack(sampled, dim=-2).flatten(-2)  # (B*M, D, Q, L*P)
    weights = attention_weights.permute(0, 2, 1, 3, 4).reshape(b * m, 1, q, n_levels * p).to(stacked.dtype)
    out = (stacked * weights).sum(-1)  # (B*M, D, Q)
    return out.view(b, m * d, q).transpose(1, 2).contiguous()


def _chunk_forward(level_maps: tuple[Tensor, ...], locations: Tensor, weights: Tensor) -> Tensor:
    """One query chunk. locations (B, q, M, L, P, 2), weights (B, q, M, L, P) -> (B * M, D, q)."""
    b, q, m, n_levels, p, _ = locations.shape
    dtype = level_maps[0].dtype
    # One contiguous copy per chunk, level-major and point-major: grid_sample is about 2x slower on strided
    # grids, and a (P, q) sample sums its points over a non-innermost dim, which the weighting and its
    # backward vectorise along q (with (q, P) the sum runs over an innermost dim of 2-8: slower on CPU,
    # docs/training.md "Throughput", session 18).
    grid = (2.0 * locations.to(dtype) - 1.0).permute(3, 0, 2, 4, 1, 5).reshape(n_levels, b * m, p, q, 2)
    wts = weights.to(dtype).permute(3, 0, 2, 4, 1).reshape(n_levels, b * m, 1, p, q)
    out = None
    # unbind, not indexing: one stack of the levels' gradients in backward instead of a zero-filled full
    # tensor per level
    for level_map, level_grid, level_wts in zip(level_maps, grid.unbind(0), wts.unbind(0)):
        s = _sample(level_map, level_grid)  # (B*M, D, P, q)
        contrib = _WeightedSum.apply(s, level_wts)  # (B*M, D, q)
        out = contrib if out is None else out + contrib
    assert out is not None
    return out


class _WeightedSum(torch.autograd.Function):
    """(s (N, D, P, q), w (N, 1, P, q)) -> (s x w).sum(2), (N, D, q), with both gradients contiguous.

    Autograd's own multiply backward lays the samples' gradient out as the broadcast operands' strides
    suggest (points innermost here), and ``grid_sample``'s backward then copies it to contiguous first, at
    every level; writing the gradient into a contiguous buffer avoids both the strided multiply and the copy
    (docs/training.md "Throughput", session 19)."""

    @staticmethod
    def forward(ctx, s: Tensor, w: Tensor) -> Tensor:  # type: ignore[override]
        ctx.save_for_backward(s, w)
        return (s * w).sum(2)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor | None, Tensor | None]:  # type: ignore[override]
        s, w = ctx.saved_tensors
        g = grad.contiguous().unsqueeze(2)  # (N, D, 1, q)
        grad_s = grad_w = None
        if ctx.needs_input_grad[0]:
            grad_s = torch.mul(g, w, out=torch.empty(s.shape, dtype=s.dtype, device=s.device))
        if ctx.needs_input_grad[1]:
            grad_w = (g * s).sum(1, keepdim=True)
        return grad_s, grad_w


def ms_deform_attn(value: Tensor, spatial_shapes: Tensor, sampling_locations: Tensor,
                   attention_weights: Tensor, query_chunk: int | None = None) -> Tensor:
    """Multi-scale deformable attention, the implementation chosen for the call.

    On CPU without autograd (inference, or inputs that need no gradient) :func:`ms_deform_attn_gather`;
    otherwise :func:`ms_deform_attn_grid`. Same contract and result as :func:`ms_deform_attn_reference`
    (see the module docstring).

    Args:
        value: (B, S, M, D).
        spatial_shapes: (L, 2) long, (H_l, W_l).
        sampling_locations: (B, Q, M, L, P, 2) normalised (x, y); 0 / 1 = outer map edges.
        attention_weights: (B, Q, M, L, P).
        query_chunk: queries per chunk (None: all at once).

    Returns:
        (B, Q, M * D).
    """
    needs_grad = torch.is_grad_enabled() and (
        value.requires_grad or sampling_locations.requires_grad or attention_weights.requires_grad)
    if not needs_grad and value.device.type == "cpu":
        return ms_deform_attn_gather(value, spatial_shapes, sampling_locations, attention_weights, query_chunk)
    return ms_deform_attn_grid(value, spatial_shapes, sampling_locations, attention_weights, query_chunk)


def ms_deform_attn_grid(value: Tensor, spatial_shapes: Tensor, sampling_locations: Tensor,
                        attention_weights: Tensor, query_chunk: int | None = None) -> Tensor:
    """Memory-bounded multi-scale deformable attention: ``grid_sample`` level by level, query chunks.

    Same contract and result as :func:`ms_deform_attn_reference` (see the module docstring).

    Args:
        value: (B, S, M, D).
        spatial_shapes: (L, 2) long, (H_l, W_l).
        sampling_locations: (B, Q, M, L, P, 2) normalised (x, y); 0 / 1 = outer map edges.
        attention_weights: (B, Q, M, L, P).
        query_chunk: queries per chunk (None: all at once, still level by level). With autograd on
            and more than one chunk, every chunk is checkpointed (recomputed in backward).

    Returns:
        (B, Q, M * D).
    """
    _check_shapes(value, spatial_shapes, sampling_locations, attention_weights)
    if value.dtype in (torch.float16, torch.bfloat16):
        # Low precision cannot hold sub-pixel positions on large maps: sample in float32, return as given.
        with torch.autocast(device_type=value.device.type, enabled=False):
            out = ms_deform_attn_grid(value.float(), spatial_shapes, sampling_locations.float(),
                                      attention_weights.float(), query_chunk)
        return out.to(value.dtype)
    b, _, m, d = value.shape
    q = sampling_locations.shape[1]
    if q == 0:
        return value.new_zeros((b, 0, m * d))
    level_maps = tuple(_level_maps(value, spatial_shapes))
    chunk = q if query_chunk is None or query_chunk <= 0 else min(int(query_chunk), q)
    use_ckpt = torch.is_grad_enabled() and chunk < q and (
        value.requires_grad or sampling_locations.requires_grad or attention_weights.requires_grad)
    parts = []
    for start in range(0, q, chunk):
        loc = sampling_locations[:, start:start + chunk]
        w = attention_weights[:, start:start + chunk]
        if use_ckpt:
            parts.append(checkpoint(_chunk_forward, level_maps, loc, w, use_reentrant=False))
        else:
            parts.append(_chunk_forward(level_maps, loc, w))
    out = parts[0] if len(parts) == 1 else torch.cat(parts, dim=-1)  # (B*M, D, Q)
    return _QueryMajor.apply(out, b)


class _QueryMajor(torch.autograd.Function):
    """(B * M, D, Q) -> (B, Q, M * D), whose gradient comes back as a contiguous (B * M, D, Q).

    Autograd's own backward of the permute would hand every level's :class:`_WeightedSum` the same permuted
    gradient, which each would copy to contiguous; this makes the one copy for all levels."""

    @staticmethod
    def forward(ctx, x: Tensor, b: int) -> Tensor:  # type: ignore[override]
        n, d, q = x.shape
        ctx.dims = (b, n // b, d, q)
        return x.view(b, n // b, d, q).permute(0, 3, 1, 2).reshape(b, q, n * d // b)

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None]:  # type: ignore[override]
        b, m, d, q = ctx.dims
        return grad.reshape(b, q, m, d).permute(0, 2, 3, 1).reshape(b * m, d, q).contiguous(), None


def _padded_table(value: Tensor, spatial_shapes: Tensor) -> tuple[Tensor, list[int], list[int]]:
    """(B, S, M, D) -> rows (B * M * S_pad, D) of every level padded with zeros (1 before, 2 after
    each row and column), the level's first row in the padded block and its padded width."""
    b, _, m, d = value.shape
    shapes = [(int(h), int(w)) for h, w in spatial_shapes.tolist()]
    blocks, starts, widths, start = [], [], [], 0
    for v, (h, w) in zip(value.split([h * w for h, w in shapes], dim=1), shapes):
        padded = F.pad(v.view(b, h, w, m, d).permute(0, 3, 1, 2, 4), (0, 0, 1, 2, 1, 2))  # (B, M, H+3, W+3, D)
        blocks.append(padded.reshape(b, m, -1, d))
        starts.append(start)
        widths.append(w + 3)
        start += (h + 3) * (w + 3)
    return torch.cat(blocks, dim=2).reshape(-1, d), starts, widths


def _gather(value: Tensor, spatial_shapes: Tensor, sampling_locations: Tensor, attention_weights: Tensor,
            query_chunk: int | None) -> Tensor:
    """:func:`ms_deform_attn_gather` after the shape checks."""
    b, _, m, d = value.shape
    _, q, _, n_levels, p, _ = sampling_locations.shape
    if q == 0:
        return value.new_zeros((b, 0, m * d))
    table, starts, widths = _padded_table(value, spatial_shapes)
    rows_per_map = table.shape[0] // (b * m)
    dev, dtype = value.device, value.dtype
    index_dtype = torch.int32 if table.shape[0] + max(widths) + 2 < 2**31 else torch.int64
    # per (level, point): map size, padded width and the level's first row, along the last dim
    size_w = spatial_shapes[:, 1].to(device=dev, dtype=dtype).repeat_interleave(p)
    size_h = spatial_shapes[:, 0].to(device=dev, dtype=dtype).repeat_interleave(p)
    width = torch.tensor(widths, device=dev, dtype=index_dtype).repeat_interleave(p)
    first = torch.tensor(starts, device=dev, dtype=index_dtype).repeat_interleave(p)
    # row of map (b, m) in the table, per (b, 1, m, 1)
    base = ((torch.arange(b, device=dev, dtype=index_dtype).view(b, 1, 1, 1) * m
             + torch.arange(m, device=dev, dtype=index_dtype).view(1, 1, m, 1)) * rows_per_map)
    chunk = q if query_chunk is None or query_chunk <= 0 else min(int(query_chunk), q)
    parts = []
    for start in range(0, q, chunk):
        loc = sampling_locations[:, start:start + chunk].to(dtype)
        n = loc.shape[1]
        loc = loc.reshape(b, n, m, n_levels * p, 2)
        # pixel coordinates (centres at integers), clamped to [-1, size]: beyond that both corners are
        # padding, so the clamp changes nothing but keeps every corner inside the padded block.
        x = torch.nan_to_num(loc[..., 0] * size_w - 0.5, nan=-1.0)
        y = torch.nan_to_num(loc[..., 1] * size_h - 0.5, nan=-1.0)
        x = torch.minimum(x.clamp(min=-1.0), size_w)
        y = torch.minimum(y.clamp(min=-1.0), size_h)
        x0, y0 = x.floor(), y.floor()
        fx, fy = x - x0, y - y0
        top_left = base + first + (y0.to(index_dtype) + 1) * width + x0.to(index_dtype) + 1  # (B, n, M, L * P)
        w = attention_weights[:, start:start + chunk].to(dtype).reshape(b, n, m, n_levels * p)
        w_bottom = w * fy
        w_top = w - w_bottom
        # a bag's rows in any order: corner-major (B, n, M, 4, L * P) keeps every copy contiguous
        rows = torch.stack([top_left, top_left + 1, top_left + width, top_left + width + 1], dim=3)
        weights = torch.stack([w_top - w_top * fx, w_top * fx, w_bottom - w_bottom * fx, w_bottom * fx], dim=3)
        rows, weights = rows.view(b * n * m, -1), weights.view(b * n * m, -1)
        out = F.embedding_bag(rows, table, per_sample_weights=weights, mode="sum")  # (B * n * M, D)
        parts.append(out.view(b, n, m * d))
    return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)


def ms_deform_attn_gather(value: Tensor, spatial_shapes: Tensor, sampling_locations: Tensor,
                          attention_weights: Tensor, query_chunk: int | None = None) -> Tensor:
    """Multi-scale deformable attention as one weighted row gather (``embedding_bag``) per query chunk.

    Same contract and result as :func:`ms_deform_attn_reference` (see the module docstring); what
    :func:`ms_deform_attn` runs on CPU without autograd. Differentiable (the gradient of value through
    ``embedding_bag``'s dense backward, of locations and weights through the per-sample weights), but
    slower to train than the ``grid_sample`` path. NaN locations read zeros.

    Args:
        value: (B, S, M, D).
        spatial_shapes: (L, 2) long, (H_l, W_l).
        sampling_locations: (B, Q, M, L, P, 2) normalised (x, y); 0 / 1 = outer map edges.
        attention_weights: (B, Q, M, L, P).
        query_chunk: queries per chunk (None: all at once); the temporaries are
            ``B * M * query_chunk * L * P * 4`` indices and weights.

    Returns:
        (B, Q, M * D), in the value's dtype (float16 / bfloat16 sampled in float32).
    """
    _check_shapes(value, spatial_shapes, sampling_locations, attention_weights)
    if value.dtype in (torch.float16, torch.bfloat16):
        with torch.autocast(device_type=value.device.type, enabled=False):
            out = _gather(value.float(), spatial_shapes, sampling_locations.float(), attention_weights.float(),
                          query_chunk)
        return out.to(value.dtype)
    return _gather(value, spatial_shapes, sampling_locations, attention_weights, query_chunk)
