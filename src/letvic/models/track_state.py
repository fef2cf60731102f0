"""The typed state carried from one frame to the next: live track queries and the temporal context.

A :class:`TrackState` holds T track queries (T may be 0) with everything the next frame needs: their
content / position embeddings, reference points, identities, scores, miss counts, classes, last
boxes, an optional memory bank, plus the previous BEV (detached) and the pose / time of the frame it
belongs to. Batch size is 1: per-track tensors keep a leading batch dim where the attention modules
expect one ((1, T, C)); per-track scalars are flat (T,).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor

from letvic.models.box_coder import BOX_SIZE

if TYPE_CHECKING:
    from letvic.models.criterion import FrameLoss


@dataclass
class TrackState:
    """T live track queries and the temporal context of the frame they were produced in.

    Attributes:
        content: (1, T, C) query content (decoder output of the track, updated by the QIM).
        pos: (1, T, C) query position embedding.
        reference: (1, T, 3) normalised reference points in [0, 1] over the BEV range, in the vehicle
            LiDAR frame of ``timestamp`` (detached).
        ids: (T,) long identity: the ClipMatcher's object identity in training, the lifecycle's track
            id at inference; -1 for a false-positive track inserted in training.
        scores: (T,) float, max class probability at the last frame.
        miss_counts: (T,) long consecutive frames below the miss score (inference).
        labels: (T,) long class index.
        boxes: (T, 9) box tensor (:mod:`letvic.models.box_coder`) at the last frame, vehicle frame.
        memory: (1, T, M, C) memory bank of past contents (None when the bank is off).
        memory_mask: (T, M) bool, True where a memory slot is EMPTY (None when the bank is off).
        class_votes: (T, K) float accumulated class evidence of each track (``TrackingConfig.class_vote_decay``;
            None when the lifecycle does not vote, and in training).
        bev: (1, H * W, C) BEV of the frame the state comes from (detached), or None.
        T_world_from_veh: (4, 4) float64 numpy pose of that frame's vehicle LiDAR, or None.
        timestamp: vehicle timestamp of that frame in seconds, or None before the first frame.
        next_id: the next fresh track id the lifecycle hands out.
    """

    content: Tensor
    pos: Tensor
    reference: Tensor
    ids: Tensor
    scores: Tensor
    miss_counts: Tensor
    labels: Tensor
    boxes: Tensor
    memory: Tensor | None = None
    memory_mask: Tensor | None = None
    class_votes: Tensor | None = None
    bev: Tensor | None = None
    T_world_from_veh: np.ndarray | None = None
    timestamp: float | None = None
    next_id: int = 0

    def __post_init__(self) -> None:
        t = self.content.shape[1]
        checks = {
            "pos": (self.pos.shape, (1, t, self.content.shape[2])),
            "reference": (self.reference.shape, (1, t, 3)),
            "ids": (self.ids.shape, (t,)),
            "scores": (self.scores.shape, (t,)),
            "miss_counts": (self.miss_counts.shape, (t,)),
            "labels": (self.labels.shape, (t,)),
            "boxes": (self.boxes.shape, (t, BOX_SIZE)),
        }
        for name, (got, want) in checks.items():
            if tuple(got) != want:
                raise ValueError(f"TrackState.{name} must have shape {want}, got {tuple(got)}")
        if (self.memory is None) != (self.memory_mask is None):
            raise ValueError("TrackState.memory and memory_mask must be given together")
        if self.memory is not None and (self.memory.shape[:2] != (1, t) or self.memory_mask.shape[0] != t):
            raise ValueError(f"TrackState.memory must be (1, {t}, M, C), got {tuple(self.memory.shape)}")
        if self.class_votes is not None and (self.class_votes.dim() != 2 or self.class_votes.shape[0] != t):
            raise ValueError(f"TrackState.class_votes must be ({t}, K), got {tuple(self.class_votes.shape)}")

    @classmethod
    def empty(cls, embed_dims: int, device: torch.device | str = "cpu", memory_len: int = 0) -> TrackState:
        """No tracks and no history (the state before a clip's first frame)."""
        z = lambda *s, dt=torch.float32: torch.zeros(*s, dtype=dt, device=device)  # noqa: E731
        mem = z(1, 0, memory_len, embed_dims) if memory_len > 0 else None
        mask = torch.zeros(0, memory_len, dtype=torch.bool, device=device) if memory_len > 0 else None
        return cls(z(1, 0, embed_dims), z(1, 0, embed_dims), z(1, 0, 3), z(0, dt=torch.long), z(0),
                   z(0, dt=torch.long), z(0, dt=torch.long), z(0, BOX_SIZE), mem, mask)

    def __len__(self) -> int:
        return self.content.shape[1]

    @property
    def embed_dims(self) -> int:
        return self.content.shape[2]

    @property
    def device(self) -> torch.device:
        return self.content.device

    def select(self, index: Tensor) -> TrackState:
        """The tracks picked by a (T,) bool mask or integer indices (the temporal context is kept)."""
        return replace(
            self,
            content=self.content[:, index], pos=self.pos[:, index], reference=self.reference[:, index],
            ids=self.ids[index], scores=self.scores[index], miss_counts=self.miss_counts[index],
            labels=self.labels[index], boxes=self.boxes[index],
            memory=None if self.memory is None else self.memory[:, index],
            memory_mask=None if self.memory_mask is None else self.memory_mask[index],
            class_votes=None if self.class_votes is None else self.class_votes[index],
        )

    def detach(self) -> TrackState:
        """A copy with no autograd history (truncates back-propagation through time)."""
        d = lambda t: None if t is None else t.detach()  # noqa: E731
        return replace(self, content=self.content.detach(), pos=self.pos.detach(), reference=self.reference.detach(),
                       boxes=self.boxes.detach(), scores=self.scores.detach(), memory=d(self.memory), bev=d(self.bev))


@dataclass
class QueryCandidates:
    """What an identity assigner sees after the decoder: N = T track queries + Q detect queries.

    Attributes:
        is_track: (N,) bool, True for queries that came from the incoming :class:`TrackState`.
        ids: (N,) long identities inherited from the state (-1 for detect queries).
        miss_counts: (N,) long miss counts inherited from the state (0 for detect queries).
        class_logits: (L, N, K) per decoder layer.
        box_codes: (L, N, 10) per decoder layer (metric centres).
        scores: (N,) max class probability of the last layer.
        labels: (N,) long argmax class of the last layer.
        boxes: (N, 9) decoded box tensor of the last layer (vehicle frame, metres).
        next_id: the next fresh track id.
        heatmap_logits: (H * W, K) BEV centre-heatmap logits when the detect queries come from it
            (``QueryInit.BEV_HEATMAP``), else None.
        heatmap_offsets: (H * W, 2) the heatmap's sub-cell centre offsets (cells) when it regresses them
            (``DecoderConfig.heatmap_offset``), else None.
        heatmap_shape: (H, W) of the heatmap (the BEV's, or the fine map's with ``DecoderConfig.fine_bev``);
            None: the BEV's.
        anchor_xy: (N, 2) metric (x, y) of each query's initial reference with BEV-heatmap queries
            (else None): the matcher's centre cost then uses it instead of the predicted centre, so the
            query born at an object's cell is the one assigned to it (a stable, anchor-like assignment).
        prior_boxes: (T, 9) the incoming tracks' boxes of the previous frame moved into this one by the ego
            motion alone (centre, heading and velocity; not advanced by the velocity), or None.
        dt: seconds since the previous frame (0 at a sequence's first frame).
        probs: (N, K) class probabilities of the last layer (those ``scores`` / ``labels`` are the max /
            argmax of), or None.
        prior_class_votes: (T, K) the incoming tracks' accumulated class evidence, or None (none yet).
    """

    is_track: Tensor
    ids: Tensor
    miss_counts: Tensor
    class_logits: Tensor
    box_codes: Tensor
    scores: Tensor
    labels: Tensor
    boxes: Tensor
    next_id: int
    heatmap_logits: Tensor | None = None
    heatmap_offsets: Tensor | None = None
    heatmap_shape: tuple[int, int] | None = None
    anchor_xy: Tensor | None = None
    prior_boxes: Tensor | None = None
    dt: float = 0.0
    probs: Tensor | None = None
    prior_class_votes: Tensor | None = None

    def __len__(self) -> int:
        return self.is_track.shape[0]


@dataclass
class IdentityAssignment:
    """Who is who after this frame, decided by the ClipMatcher (training) or the Lifecycle (inference).

    Attributes:
        ids: (N,) long identity of each query after this frame (-1: none / background).
        keep: (N,) bool, the query becomes a track of the next frame (the QIM may still drop some in
            training and add false positives).
        miss_counts: (N,) long updated miss counts.
        report: (N,) bool, reported as a tracked object of this frame.
        next_id: the next fresh track id after this frame.
        iou: (N,) BEV IoU of each query's box with its assigned object (0 where none), training only.
        loss: the frame's loss (:class:`letvic.models.criterion.FrameLoss`) when the assigner is the
            training criterion, else None.
        box_from: (N,) long, the query whose box and reference each query reports and carries on (a
            live track refreshed from a detect query, ``TrackingConfig.refresh_radius``), or None
            (every query its own).
        scores: (N,) the scores the lifecycle judged and reported by, when they differ from the
            queries' own (a refreshed track confirmed by its detection, ``TrackingConfig.refresh_score``),
            else None.
        labels: (N,) the classes reported, when they differ from the queries' own (a refreshed track
            reporting its detection's class, ``TrackingConfig.refresh_class``), else None.
        velocity: (N, 2) m/s, the velocities reported and carried on, when they differ from the queries' own
            boxes' (tracks filtered from their measured motion, ``TrackingConfig.velocity_gain``), else None.
        class_votes: (N, K) each query's accumulated class evidence after this frame, carried on by the
            tracks (``TrackingConfig.class_vote_decay``), else None.
    """

    ids: Tensor
    keep: Tensor
    miss_counts: Tensor
    report: Tensor
    next_id: int
    iou: Tensor | None = None
    loss: FrameLoss | None = None
    box_from: Tensor | None = None
    scores: Tensor | None = None
    labels: Tensor | None = None
    velocity: Tensor | None = None
    class_votes: Tensor | None = None
