"""ClipMatcher: the training-time identity assigner and loss (MOTR / UniAD semantics).

Per frame:

1. **Inherited identities.** A track query keeps the object it was assigned on earlier frames (by
   track id); once that object is absent from the frame's GT, its target is background.
2. **Hungarian matching** (scipy ``linear_sum_assignment``) of the NEW (detect) queries to the GT
   objects no live track query holds, on the last decoder layer, with cost
   ``match_cls_cost x focal cost + match_box_cost x L1`` on the first 8 box-code entries (with
   BEV-heatmap queries the centre entries of a query are its initial reference, its birth cell).
3. **Loss** for every decoder layer with the same assignment: sigmoid focal loss over all queries and
   classes (gamma 2, alpha 0.25, x ``cls_weight``) + weighted L1 on the box code of matched queries
   (x ``box_weight``, ``code_weights``), each normalised by the number of GT boxes of the frame
   (averaged over processes with ``torch.distributed`` when it is initialised, min 1).
4. With BEV-heatmap detect queries (``QueryInit.BEV_HEATMAP``): ``heatmap_weight`` x CenterNet's
   Gaussian focal loss of the heatmap (:mod:`letvic.models.heatmap`), same normaliser; with its offset
   regression (``DecoderConfig.heatmap_offset``) also ``heatmap_offset_weight`` x the L1 of the sub-cell
   offsets at the GT cells.
5. With ``LossConfig.intermediate_tracked_positives`` (CO-MOT's coopetition), the decoder layers
   before the last also give each tracked object to a detect query (Hungarian among the detect queries
   the exclusive assignment left as background), so detect queries learn from every object; the last
   layer's exclusive assignment alone decides identities and keeps duplicates down. With
   ``LossConfig.last_layer_tracked_positives`` the last layer's loss takes the same targets (the
   identities still come from the exclusive assignment): the detect queries keep re-detecting tracked
   objects, as the inference refresh expects of them, instead of learning to fall silent on them.
6. Optional location terms (``LossConfig.match_iou_cost``, ``iou_weight``; 0 as released): the
   bird's-eye-view GIoU of :mod:`letvic.models.giou` in the matching cost and as a loss per layer.

Losses are summed over layers and over the frames of a clip. Each frame's loss is returned with the
assignment (``StepOutput.assignment.loss``); :meth:`ClipMatcher.clip_loss` (or
:func:`sum_frame_losses`) gives the clip total. The model does not own this object: the training loop creates it and passes it to
:meth:`letvic.models.letvic.LETVIC.step` as the identity assigner.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
from scipy.optimize import linear_sum_assignment
from torch import Tensor

from letvic.models.box_coder import decode, encode
from letvic.models.config import BEVEncoderConfig, LossConfig
from letvic.models.giou import aligned_bev_giou, pairwise_bev_giou
from letvic.models.heatmap import gaussian_focal_loss, heatmap_targets, offset_loss
from letvic.models.inputs import GroundTruth
from letvic.models.query_interaction import bev_iou
from letvic.models.track_state import IdentityAssignment, QueryCandidates

#: box-code entries used by the matching cost (centre, size, heading; not velocity)
MATCH_CODE_ENTRIES = 8


def sigmoid_focal_loss(logits: Tensor, targets: Tensor, gamma: float, alpha: float) -> Tensor:
    """Element-wise sigmoid focal loss; logits and {0, 1} targets of the same shape."""
    p = torch.sigmoid(logits)
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    a_t = alpha * targets + (1 - alpha) * (1 - targets)
    return a_t * (1 - p_t) ** gamma * ce


def focal_match_cost(logits: Tensor, gt_labels: Tensor, gamma: float, alpha: float, eps: float = 1e-12) -> Tensor:
    """(Q, K) logits, (G,) labels -> (Q, G) focal classification cost (DETR-style)."""
    p = torch.sigmoid(logits)
    neg = -(1 - p + eps).log() * (1 - alpha) * p.pow(gamma)
    pos = -(p + eps).log() * alpha * (1 - p).pow(gamma)
    return pos[:, gt_labels] - neg[:, gt_labels]


def normalizer(num_boxes: int, device: torch.device) -> Tensor:
    """Number of GT boxes averaged over processes (all-reduce when distributed), at least 1."""
    n = torch.tensor(float(num_boxes), device=device)
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.all_reduce(n)
        n = n / torch.distributed.get_world_size()
    return n.clamp_min(1.0)


@dataclass
class FrameLoss:
    """Losses of one frame: (L,) per decoder layer, already weighted and normalised.

    Attributes:
        cls: (L,) focal classification loss x cls_weight. box: (L,) L1 loss x box_weight, plus the
            GIoU loss x iou_weight when it is on.
        num_gt: GT boxes of the frame. num_matched: queries with an assigned object.
        heatmap: () BEV heatmap loss x heatmap_weight (None without BEV-heatmap queries).
        offset: () sub-cell offset loss x heatmap_offset_weight (None without the offset regression).
    """

    cls: Tensor
    box: Tensor
    num_gt: int
    num_matched: int
    heatmap: Tensor | None = None
    offset: Tensor | None = None

    @property
    def total(self) -> Tensor:
        total = self.cls.sum() + self.box.sum()
        for extra in (self.heatmap, self.offset):
            if extra is not None:
                total = total + extra
        return total


@dataclass
class ClipLoss:
    """Sum over the frames of a clip; ``total`` is what the optimiser minimises."""

    total: Tensor
    cls: Tensor
    box: Tensor
    frames: list[FrameLoss] = field(default_factory=list)

    @property
    def heatmap(self) -> float:
        """Summed heatmap loss of the clip (0.0 without BEV-heatmap queries), for logging."""
        return float(sum(float(f.heatmap.detach()) for f in self.frames if f.heatmap is not None))

    @property
    def offset(self) -> float:
        """Summed sub-cell offset loss of the clip (0.0 without the offset regression), for logging."""
        return float(sum(float(f.offset.detach()) for f in self.frames if f.offset is not None))


class ClipMatcher:
    """Training identity assigner + loss over a clip (see the module docstring).

    Args:
        cfg: loss weights. num_classes: K.
        encoder: the BEV encoder configuration (grid and shape of the heatmap); needed only when the
            model's detect queries come from the BEV heatmap.
    """

    def __init__(self, cfg: LossConfig, num_classes: int, encoder: BEVEncoderConfig | None = None) -> None:
        if len(cfg.code_weights) != 10:
            raise ValueError(f"LossConfig.code_weights needs 10 values, got {len(cfg.code_weights)}")
        self.cfg = cfg
        self.num_classes = num_classes
        self.encoder = encoder
        self.frames: list[FrameLoss] = []
        self._identity: dict[str, int] = {}
        self._anonymous = 0

    def start_clip(self) -> None:
        """Forget the identities and losses of the previous clip."""
        self.frames = []
        self._identity = {}
        self._anonymous = 0

    def identity_of(self, track_id: str) -> int:
        """Stable integer identity of a GT track-id string within the clip; an empty id ("" = unknown)
        gets a fresh identity every time (such an object can never be inherited by a track)."""
        if track_id == "":
            self._anonymous += 1
            return self._identity.setdefault(f"\0anonymous{self._anonymous}", len(self._identity))
        return self._identity.setdefault(track_id, len(self._identity))

    def match(self, candidates: QueryCandidates, gt: GroundTruth, gt_ids: list[int] | None = None) -> Tensor:
        """(N,) long index of each query's GT object (-1: background); ``gt_ids`` = identities of the GT."""
        n = len(candidates)
        device = candidates.ids.device
        target = torch.full((n,), -1, dtype=torch.long, device=device)
        if gt_ids is None:
            gt_ids = [self.identity_of(t) for t in gt.track_ids]
        where = {ident: g for g, ident in enumerate(gt_ids)}
        held = set()
        track_idx = candidates.is_track.nonzero().flatten().tolist()
        ids = candidates.ids.tolist()
        for q in track_idx:
            g = where.get(ids[q]) if ids[q] >= 0 else None
            if g is not None and g not in held:
                target[q] = g
                held.add(g)
        free_gt = [g for g in range(len(gt)) if g not in held]
        self._hungarian(candidates, gt, (~candidates.is_track).nonzero().flatten(), free_gt, target)
        return target

    def shared_targets(self, candidates: QueryCandidates, gt: GroundTruth, target: Tensor) -> Tensor:
        """(N,) loss targets with tracked objects shared (``LossConfig.intermediate_tracked_positives``: the
        layers before the last; ``last_layer_tracked_positives``: the last): ``target``, plus the GT objects
        that track queries hold Hungarian-matched to the detect queries ``target`` leaves as background
        (CO-MOT's coopetition: tracked objects are positives for detect queries too; the exclusive
        ``target`` alone decides identities)."""
        out = target.clone()
        held = sorted(set(target[candidates.is_track & (target >= 0)].tolist()))
        free_q = ((~candidates.is_track) & (target < 0)).nonzero().flatten()
        self._hungarian(candidates, gt, free_q, held, out)
        return out

    def _hungarian(self, candidates: QueryCandidates, gt: GroundTruth, queries: Tensor, gt_index: list[int],
                   target: Tensor) -> None:
        """Match ``queries`` (indices) to the GT objects ``gt_index`` on the last layer (in place into
        ``target``), cost ``match_cls_cost x focal + match_box_cost x L1 (- match_iou_cost x GIoU)``."""
        if not gt_index or queries.numel() == 0:
            return
        cfg = self.cfg
        device = target.device
        free = torch.as_tensor(gt_index, dtype=torch.long, device=device)
        with torch.no_grad():
            logits = candidates.class_logits[-1, queries].float()
            pred = candidates.box_codes[-1, queries, :MATCH_CODE_ENTRIES].float()
            if candidates.anchor_xy is not None:  # BEV-heatmap queries: centre cost from the birth cell
                pred = torch.cat([candidates.anchor_xy[queries].float(), pred[:, 2:]], 1)
            tgt = encode(gt.boxes[free])[:, :MATCH_CODE_ENTRIES]
            cost = (cfg.match_cls_cost * focal_match_cost(logits, gt.labels[free], cfg.focal_gamma, cfg.focal_alpha)
                    + cfg.match_box_cost * torch.cdist(pred, tgt, p=1))
            if cfg.match_iou_cost:
                boxes = decode(candidates.box_codes[-1, queries].float())
                if candidates.anchor_xy is not None:
                    boxes = torch.cat([candidates.anchor_xy[queries].float(), boxes[:, 2:]], 1)
                cost = cost - cfg.match_iou_cost * pairwise_bev_giou(boxes, gt.boxes[free].float())
        rows, cols = linear_sum_assignment(np.nan_to_num(cost.cpu().numpy(), nan=1e6, posinf=1e6))
        target[queries[torch.as_tensor(rows, dtype=torch.long, device=device)]] = free[
            torch.as_tensor(cols, dtype=torch.long, device=device)]

    def frame_loss(self, candidates: QueryCandidates, gt: GroundTruth, target: Tensor,
                   intermediate: Tensor | None = None) -> FrameLoss:
        """Focal + L1 (+ GIoU) losses of every decoder layer for the assignment ``target`` (N,); the layers
        before the last use ``intermediate`` (N,) instead when it is given."""
        cfg = self.cfg
        logits = candidates.class_logits.float()  # (L, N, K)
        codes = candidates.box_codes.float()  # (L, N, 10)
        num = normalizer(len(gt), logits.device)
        n_layers = logits.shape[0]
        targets = [target if intermediate is None or lvl == n_layers - 1 else intermediate for lvl in range(n_layers)]
        code_w = torch.as_tensor(cfg.code_weights, dtype=codes.dtype, device=codes.device)
        cls, box = [], []
        for lvl, t in enumerate(targets):
            onehot = torch.zeros_like(logits[lvl])
            matched = (t >= 0).nonzero().flatten()
            if matched.numel():
                onehot[matched, gt.labels[t[matched]]] = 1.0
            cls.append(sigmoid_focal_loss(logits[lvl], onehot, cfg.focal_gamma, cfg.focal_alpha).sum())
            if not matched.numel():
                box.append(codes[lvl].sum() * 0.0)
                continue
            gt_boxes = gt.boxes[t[matched]]
            tgt = encode(gt_boxes)
            diff = (codes[lvl, matched] - torch.nan_to_num(tgt)).abs() * (code_w * torch.isfinite(tgt))
            layer_box = cfg.box_weight * diff.sum()
            if cfg.iou_weight:
                giou = aligned_bev_giou(decode(codes[lvl, matched]), gt_boxes.float())
                layer_box = layer_box + cfg.iou_weight * (1.0 - giou).sum()
            box.append(layer_box)
        cls = cfg.cls_weight * torch.stack(cls) / num
        box = torch.stack(box) / num
        matched = (target >= 0).nonzero().flatten()
        heatmap = offset = None
        if candidates.heatmap_logits is not None:
            if self.encoder is None:
                raise ValueError("the model's detect queries come from the BEV heatmap: construct ClipMatcher "
                                 "with encoder=model.cfg.encoder")
            grid, shape = self.encoder.grid, candidates.heatmap_shape or self.encoder.bev_shape
            centres = heatmap_targets(gt.boxes.float(), gt.labels, grid, shape, self.num_classes,
                                      cfg.heatmap_min_radius)
            heatmap = cfg.heatmap_weight * gaussian_focal_loss(candidates.heatmap_logits, centres) / num
            if candidates.heatmap_offsets is not None:
                offset = cfg.heatmap_offset_weight * offset_loss(candidates.heatmap_offsets, gt.boxes.float(),
                                                                 grid, shape) / num
        return FrameLoss(cls=cls, box=box, num_gt=len(gt), num_matched=int(matched.numel()), heatmap=heatmap,
                         offset=offset)

    def assign(self, candidates: QueryCandidates, gt: GroundTruth | None) -> IdentityAssignment:
        """Assign identities for one frame and record its loss (see the module docstring)."""
        if gt is None:
            raise ValueError("ClipMatcher needs the frame's ground truth (prepare inputs with with_gt=True)")
        gt_ids = [self.identity_of(t) for t in gt.track_ids]
        target = self.match(candidates, gt, gt_ids)
        intermediate, last = None, target
        cfg = self.cfg
        if (cfg.intermediate_tracked_positives or cfg.last_layer_tracked_positives) and bool(candidates.is_track.any()):
            shared = self.shared_targets(candidates, gt, target)
            intermediate = shared if cfg.intermediate_tracked_positives else target
            last = shared if cfg.last_layer_tracked_positives else target
        loss = self.frame_loss(candidates, gt, last, intermediate)
        self.frames.append(loss)
        matched = target >= 0
        ids = torch.full_like(target, -1)
        iou = torch.zeros(len(candidates), device=target.device)
        if bool(matched.any()):
            ids[matched] = torch.as_tensor(gt_ids, dtype=torch.long, device=target.device)[target[matched]]
            iou[matched] = bev_iou(candidates.boxes[matched].detach().float(), gt.boxes[target[matched]])
        return IdentityAssignment(ids=ids, keep=matched, miss_counts=torch.zeros_like(candidates.miss_counts),
                                  report=matched, next_id=candidates.next_id, iou=iou, loss=loss)

    def clip_loss(self) -> ClipLoss:
        """Sum of the frame losses assigned since :meth:`start_clip` (each step's output also carries its
        own, ``StepOutput.assignment.loss``; :func:`sum_frame_losses` adds any list of them)."""
        if not self.frames:
            raise ValueError("ClipMatcher.clip_loss: no frame was assigned since start_clip()")
        return sum_frame_losses(self.frames)


def sum_frame_losses(frames: list[FrameLoss]) -> ClipLoss:
    """Sum frame losses over a clip: (L,) per-layer sums and the scalar total."""
    if not frames:
        raise ValueError("sum_frame_losses: no frame losses")
    cls = torch.stack([f.cls for f in frames]).sum(0)
    box = torch.stack([f.box for f in frames]).sum(0)
    total = torch.stack([f.total for f in frames]).sum()
    return ClipLoss(total=total, cls=cls, box=box, frames=list(frames))
