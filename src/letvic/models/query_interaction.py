"""Query Interaction Module: turns this frame's decoder outputs into next frame's track queries.

Three parts, applied in :meth:`QueryInteraction.forward`:

1. **Selection** of the queries that become tracks: those the identity assigner keeps. In training
   additionally: only tracks whose box overlaps its object with BEV IoU > ``train_keep_iou``, a
   random drop of each with probability ``train_drop_prob``, and false-positive insertion (about
   ``train_fp_ratio`` x the kept count, the highest-scoring unassigned detect queries, identity -1,
   so they learn to be background next frame).
2. Optional **memory bank**: each track's projected content is pushed into a FIFO of length M and the
   content attends over it (temporal attention + FFN).
3. **Update**: self-attention among the tracks, an FFN, then residual FFNs that update the content
   and the position embedding (MOTR / UniAD QIM, hidden width = C).

:func:`advance_tracks` moves the track references to the next frame: by the predicted velocity x dt,
then through the ego motion ``T_curr_from_prev``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch
from torch import Tensor, nn

from letvic.geometry.bev_grid import BEVGrid
from letvic.models.config import DecoderConfig, TrackingConfig
from letvic.models.decoder import metric_to_normalized, normalized_to_metric
from letvic.models.track_state import IdentityAssignment, QueryCandidates, TrackState
from letvic.ops.dropout import Dropout

#: references are kept this far inside (0, 1) so inverse_sigmoid stays finite
_REF_EPS = 1e-4


def _ffn(c: int, hidden: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Linear(c, hidden), nn.ReLU(inplace=True), Dropout(dropout), nn.Linear(hidden, c),
                         Dropout(dropout))


def bev_iou(a: Tensor, b: Tensor) -> Tensor:
    """Element-wise rotated BEV IoU of box tensors a, b (N, 9) -> (N,) (exact polygons, no gradient).

    Used on the few matched queries of a frame only. (A nearest-axis approximation would flip a
    45-degree box between its length and width and report IoU ~0.3 for a perfect prediction.)
    """
    from shapely.geometry import Polygon

    from letvic.models.box_coder import tensor_to_boxes

    if a.shape[0] == 0:
        return a.new_zeros(0)
    ca = tensor_to_boxes(a).corners_bev()
    cb = tensor_to_boxes(b).corners_bev()
    out = []
    for pa, pb in zip(ca, cb):
        if not (np.isfinite(pa).all() and np.isfinite(pb).all()):
            out.append(0.0)
            continue
        ga, gb = Polygon(pa), Polygon(pb)
        inter = ga.intersection(gb).area if ga.is_valid and gb.is_valid else 0.0
        union = ga.area + gb.area - inter
        out.append(inter / union if union > 1e-9 else 0.0)
    return torch.tensor(out, dtype=a.dtype, device=a.device)


def advance_tracks(state: TrackState, dt: float, T_curr_from_prev: Tensor | None, grid: BEVGrid) -> TrackState:
    """Move track references and boxes from the previous vehicle frame into the current one.

    The reference centre moves by the box's predicted velocity x ``dt`` (seconds), then through the
    ego motion ``T_curr_from_prev`` ((1, 4, 4), previous vehicle LiDAR -> current; None = no motion).
    Box yaw and velocity are rotated with it. References are clamped into (0, 1).
    """
    if len(state) == 0 or (dt == 0.0 and T_curr_from_prev is None):
        return state
    ref = state.reference.detach()
    xyz = normalized_to_metric(ref, grid)  # (1, T, 3)
    vel = state.boxes[:, 7:9].detach().to(xyz.dtype)
    xyz = torch.cat([xyz[..., :2] + vel[None] * dt, xyz[..., 2:]], dim=-1)
    boxes = state.boxes.detach().clone()
    if T_curr_from_prev is not None:
        T = T_curr_from_prev[0].to(xyz.dtype)
        xyz = xyz @ T[:3, :3].T + T[:3, 3]
        boxes[:, 0:3] = boxes[:, 0:3] @ T[:3, :3].T + T[:3, 3]
        boxes[:, 7:9] = boxes[:, 7:9] @ T[:2, :2].T
        boxes[:, 6] = boxes[:, 6] + torch.atan2(T[1, 0], T[0, 0])
    ref = metric_to_normalized(xyz, grid).clamp(_REF_EPS, 1.0 - _REF_EPS)
    return replace(state, reference=ref, boxes=boxes)


class MemoryBank(nn.Module):
    """Per-track FIFO of past contents and a temporal attention over it (UniAD-style, hidden width C)."""

    def __init__(self, embed_dims: int, num_heads: int, length: int, dropout: float) -> None:
        super().__init__()
        self.length = length
        self.save_proj = nn.Linear(embed_dims, embed_dims)
        self.temporal_attn = nn.MultiheadAttention(embed_dims, num_heads, dropout=dropout, batch_first=True)
        self.temporal_ffn = _ffn(embed_dims, embed_dims, dropout)
        self.norms = nn.ModuleList(nn.LayerNorm(embed_dims) for _ in range(2))
        self.dropout = Dropout(dropout)

    def forward(self, content: Tensor, memory: Tensor, empty: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """
        Args:
            content: (1, T, C); memory: (1, T, M, C); empty: (T, M) bool, True for an empty slot.

        Returns:
            (updated content (1, T, C), new memory (1, T, M, C), new empty mask (T, M)). The current
            content is pushed first, so every track attends over at least one slot.
        """
        memory = torch.cat([memory[:, :, 1:], self.save_proj(content)[:, :, None]], dim=2)
        empty = torch.cat([empty[:, 1:], torch.zeros_like(empty[:, :1])], dim=1)
        if content.shape[1] == 0:
            return content, memory, empty
        q = content[0][:, None]  # (T, 1, C): each track a batch of one query
        att = self.temporal_attn(q, memory[0], memory[0], key_padding_mask=empty, need_weights=False)[0]
        x = self.norms[0](q + self.dropout(att))
        x = self.norms[1](x + self.temporal_ffn(x))
        return x[:, 0][None], memory, empty


class QueryInteraction(nn.Module):
    """Selection + optional memory bank + update of track queries (see the module docstring)."""

    def __init__(self, embed_dims: int, decoder: DecoderConfig, tracking: TrackingConfig) -> None:
        super().__init__()
        self.tracking = tracking
        c, drop = embed_dims, decoder.dropout
        self.self_attn = nn.MultiheadAttention(c, decoder.num_heads, dropout=drop, batch_first=True)
        self.ffn = _ffn(c, c, drop)
        self.pos_ffn = _ffn(c, c, drop)
        self.content_ffn = _ffn(c, c, drop)
        self.norm_attn, self.norm_ffn = nn.LayerNorm(c), nn.LayerNorm(c)
        self.norm_pos, self.norm_content = nn.LayerNorm(c), nn.LayerNorm(c)
        self.dropout = Dropout(drop)
        self.memory_bank = (MemoryBank(c, decoder.num_heads, decoder.memory_bank_len, drop)
                            if decoder.memory_bank else None)

    def select(self, candidates: QueryCandidates, assignment: IdentityAssignment) -> Tensor:
        """(N,) bool: queries that become tracks (training adds IoU filter, random drop, false positives)."""
        keep = assignment.keep.clone()
        if not self.training:
            return keep
        cfg = self.tracking
        if assignment.iou is not None:
            keep &= assignment.iou > cfg.train_keep_iou
        if cfg.train_drop_prob > 0 and bool(keep.any()):
            keep &= torch.rand(keep.shape, device=keep.device) >= cfg.train_drop_prob
        n_kept = int(keep.sum())
        if cfg.train_fp_ratio > 0 and n_kept > 0:
            n_fp = int(torch.bernoulli(torch.full((n_kept,), cfg.train_fp_ratio)).sum())
            pool = (~candidates.is_track & (assignment.ids < 0) & ~keep).nonzero().flatten()
            if n_fp > 0 and pool.numel() > 0:
                top = candidates.scores.detach()[pool].topk(min(n_fp, pool.numel())).indices
                keep[pool[top]] = True
        return keep

    def forward(self, hidden: Tensor, pos: Tensor, reference: Tensor, candidates: QueryCandidates,
                assignment: IdentityAssignment, memory: Tensor | None = None,
                memory_empty: Tensor | None = None) -> TrackState:
        """
        Args:
            hidden: (1, N, C) last decoder layer output of all N queries.
            pos: (1, N, C) their position embeddings.
            reference: (1, N, 3) their last refined normalised references.
            candidates, assignment: what the decoder produced and who is who.
            memory, memory_empty: (1, N, M, C) and (N, M) memory of the N queries (bank on only).

        Returns:
            The next frame's :class:`TrackState` (tracks only; the caller adds the temporal context).
        """
        keep = self.select(candidates, assignment)
        idx = keep.nonzero().flatten()
        content, qpos = hidden[:, idx], pos[:, idx]
        mem = mem_empty = None
        if self.memory_bank is not None:
            if memory is None or memory_empty is None:
                raise ValueError("the memory bank is on: pass memory and memory_empty")
            content, mem, mem_empty = self.memory_bank(content, memory[:, idx], memory_empty[idx])
        if idx.numel() > 0:
            q = content + qpos
            x = self.norm_attn(content + self.dropout(self.self_attn(q, q, content, need_weights=False)[0]))
            x = self.norm_ffn(x + self.ffn(x))
            qpos = self.norm_pos(qpos + self.pos_ffn(x))
            content = self.norm_content(content + self.content_ffn(x))
        return TrackState(
            content=content, pos=qpos,
            reference=reference[:, idx].detach().clamp(_REF_EPS, 1.0 - _REF_EPS),
            ids=assignment.ids[idx], scores=candidates.scores[idx].detach(),
            miss_counts=assignment.miss_counts[idx], labels=candidates.labels[idx],
            boxes=candidates.boxes[idx].detach(), memory=mem, memory_mask=mem_empty,
            class_votes=None if assignment.class_votes is None else assignment.class_votes[idx],
            next_id=assignment.next_id,
        )
