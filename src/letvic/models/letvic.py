"""The LET-VIC model: per-side pillar encoders, a shared BEV trunk, the cooperative BEV encoder, the
track-query decoder with its heads, and the query interaction module - driven frame by frame by
:meth:`LETVIC.step`.

``step`` is the same function in training and at inference. The single difference - who decides the
identities of the queries - is its ``assigner`` argument: the criterion's
:class:`~letvic.models.criterion.ClipMatcher` (ground truth) in training, the
:class:`~letvic.models.lifecycle.Lifecycle` (scores) at inference. LET-V (``use_infrastructure``
False) runs exactly the path of a frame whose infrastructure sweep is missing.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
import torch
from torch import Tensor, nn

from letvic.data.objects import Detections, TrackedObjects
from letvic.data.structures import CooperativeFrame
from letvic.models.bev_encoder import BEVEncoder, SideFeatures
from letvic.models.box_coder import decode, tensor_to_boxes
from letvic.models.codec import MessageCodec
from letvic.models.config import ModelConfig, QueryInit
from letvic.models.decoder import TrackDecoder, normalized_to_metric
from letvic.models.duplicates import suppress_duplicates
from letvic.models.fine_bev import FineBEV
from letvic.models.heads import DetectionHeads
from letvic.models.heatmap import BEVHeatmapQueries, HeatmapQueries
from letvic.models.inputs import GroundTruth, ModelInputs, prepare_inputs
from letvic.models.pillars import PillarEncoder
from letvic.models.query_interaction import QueryInteraction, advance_tracks
from letvic.models.track_state import IdentityAssignment, QueryCandidates, TrackState
from letvic.models.trunk import BEVTrunk


class IdentityAssigner(Protocol):
    """Decides who is who after the decoder: ClipMatcher (training) or Lifecycle (inference)."""

    def assign(self, candidates: QueryCandidates, gt: GroundTruth | None) -> IdentityAssignment: ...


@dataclass
class StepOutput:
    """Everything one step produced, for N = Q detect + T track queries (track queries first).

    Attributes:
        class_logits: (L, N, K) per decoder layer.
        box_codes: (L, N, 10) per decoder layer (metric centres).
        references: (L + 1, N, 3) normalised reference points (input, then after each layer).
        query_ids: (N,) long identities after the assignment (-1: none).
        is_track: (N,) bool, query came from the incoming state.
        scores: (N,) float max class probability (last layer). labels: (N,) long.
        boxes: (N, 9) decoded box tensor of the last layer (vehicle LiDAR frame).
        class_probs: (N, K) class probabilities of the box each query reports (a refreshed track's: its
            refreshing detection's), last layer.
        report: (N,) bool, reported by the assigner.
        assignment: the assigner's full decision.
        state: the next frame's :class:`TrackState` (tracks + this frame's BEV, pose, time).
        bev: (1, H * W, C) this frame's BEV features.
    """

    class_logits: Tensor
    box_codes: Tensor
    references: Tensor
    query_ids: Tensor
    is_track: Tensor
    scores: Tensor
    labels: Tensor
    boxes: Tensor
    class_probs: Tensor
    report: Tensor
    assignment: IdentityAssignment
    state: TrackState
    bev: Tensor

    def tracked_objects(self, classes: tuple[str, ...], classes_per_track: int = 1) -> TrackedObjects:
        """The reported objects with their track ids (vehicle LiDAR frame); ``classes``: the model's (K).

        With ``classes_per_track`` c > 1 each reported track is listed under its c most likely classes -
        by its accumulated class votes (``assignment.class_votes``) where the lifecycle keeps them, else by
        this frame's ``class_probs`` - its reported class at its score, each other class at
        ``score x v_class / v_reported``; every entry's id is then ``track_id x K + class index`` (its track:
        ``id // K``), so a track whose reported class flips keeps one unbroken identity under each class
        (:class:`letvic.models.config.TrackingConfig` ``track_classes``)."""
        sel = self.report.nonzero().flatten()
        scores, labels, ids = self.scores.detach().float()[sel], self.labels[sel], self.query_ids[sel]
        k = len(classes)
        source = torch.arange(len(sel), device=sel.device)
        if classes_per_track > 1:
            votes = self.assignment.class_votes if self.assignment.class_votes is not None else self.class_probs
            votes = votes.detach().float()[sel].clamp_min(0.0)
            own = votes.gather(1, labels[:, None]).clamp_min(1e-12)
            per_class = scores[:, None] * (votes / own).clamp(max=1.0)  # (T, K) score x v_class / v_reported
            scores, labels, source = _with_other_classes(scores, labels, per_class, classes_per_track)
            ids = ids[source] * k + labels
        return TrackedObjects(
            boxes=tensor_to_boxes(self.boxes[sel[source]].float(), "vehicle_lidar"),
            class_names=_class_names(labels, classes),
            scores=scores.cpu().numpy(),
            track_ids=ids.cpu().numpy().astype(np.int64),
        )

    def detections(self, classes: tuple[str, ...], min_score: float = 0.0, max_boxes: int | None = None,
                   duplicate_radius: float = 0.0, classes_per_query: int = 1,
                   duplicate_min_m: float = 0.0) -> Detections:
        """Every query's last-layer box as a detection (best ``max_boxes`` scoring >= ``min_score``), with
        centre-distance duplicates removed when ``duplicate_radius`` > 0 (:mod:`letvic.models.duplicates`; the
        radius at least ``duplicate_min_m`` metres).

        With ``classes_per_query`` c > 1 each box is also a candidate under its c - 1 next most probable
        classes, scored by their probabilities (``class_probs``), beside its own (reported) class and score;
        the duplicate removal and the ``max_boxes`` cut then run over all (box, class) candidates (DETR3D's
        NMS-free decoding takes its top scores over query x class pairs the same way)."""
        scores, labels, source = _with_other_classes(self.scores.detach().float(), self.labels,
                                                     self.class_probs.detach().float(), classes_per_query)
        order = torch.argsort(scores, descending=True)
        order = order[scores[order] >= min_score]
        if duplicate_radius > 0:
            order = order[suppress_duplicates(self.boxes[source[order]], labels[order], scores[order],
                                              duplicate_radius, min_radius_m=duplicate_min_m)]
        order = order[:max_boxes]
        return Detections(tensor_to_boxes(self.boxes[source[order]].float(), "vehicle_lidar"),
                          _class_names(labels[order], classes), scores[order].cpu().numpy())


def _with_other_classes(scores: Tensor, labels: Tensor, per_class: Tensor, classes_per_entry: int,
                        ) -> tuple[Tensor, Tensor, Tensor]:
    """N entries, then each entry again under its next ``classes_per_entry - 1`` best classes (at most K - 1):
    (scores, labels, source), the added ones scored by ``per_class`` (N, K) at their class, ranked by it with
    the entry's own class excluded, ``source`` the index of the entry each row repeats."""
    source = torch.arange(len(scores), device=scores.device)
    extra = min(classes_per_entry, per_class.shape[1]) - 1
    if extra <= 0 or len(scores) == 0:
        return scores, labels, source
    more_scores, more_labels = per_class.scatter(1, labels[:, None], -1.0).topk(extra, dim=1)  # (N, extra)
    return (torch.cat([scores, more_scores.flatten()]), torch.cat([labels, more_labels.flatten()]),
            torch.cat([source, source.repeat_interleave(extra)]))


def _class_names(labels: Tensor, classes: tuple[str, ...]) -> np.ndarray:
    return np.array([classes[i] for i in labels.cpu().tolist()], dtype=object)


class LETVIC(nn.Module):
    """LET-VIC (and LET-V with ``cfg.use_infrastructure = False``).

    Args:
        cfg: the model configuration (see :mod:`letvic.models.config`).
        bf16: run the forward under bfloat16 autocast (outputs are returned in float32).
    """

    def __init__(self, cfg: ModelConfig, bf16: bool = False) -> None:
        super().__init__()
        self.cfg = cfg
        self.bf16 = bf16
        c = cfg.encoder.embed_dims
        if cfg.use_infrastructure and cfg.vehicle_pillars.out_channels != cfg.infrastructure_pillars.out_channels:
            raise ValueError("both sides' pillar nets must have the same out_channels (one shared trunk)")
        self.grid = cfg.encoder.grid
        self.vehicle_pillars = PillarEncoder(cfg.vehicle_pillars)
        self.infrastructure_pillars = PillarEncoder(cfg.infrastructure_pillars) if cfg.use_infrastructure else None
        self.trunk = BEVTrunk(cfg.trunk, cfg.vehicle_pillars.out_channels)
        #: the infrastructure message codec (None: the maps are used as they are, the released model)
        self.message = (MessageCodec(cfg.message, cfg.trunk.fpn_channels, cfg.trunk.num_levels)
                        if cfg.message.enabled and cfg.use_infrastructure else None)
        self.encoder = BEVEncoder(cfg.encoder, cfg.trunk.num_levels)
        self.query_embedding = self.reference_points = self.heatmap_queries = None
        if cfg.decoder.query_init is QueryInit.LEARNED:
            self.query_embedding = nn.Embedding(cfg.decoder.num_queries, 2 * c)
            self.reference_points = nn.Linear(c, 3)
            nn.init.xavier_uniform_(self.reference_points.weight)
            nn.init.zeros_(self.reference_points.bias)
        else:
            self.heatmap_queries = BEVHeatmapQueries(c, cfg.num_classes, cfg.decoder.num_queries,
                                                     offset=cfg.decoder.heatmap_offset)
        with_infrastructure = cfg.decoder.fine_bev_infrastructure and cfg.use_infrastructure
        self.fine_bev = FineBEV(c, self.grid, infrastructure=with_infrastructure) if cfg.decoder.fine_bev else None
        self.decoder = TrackDecoder(cfg.decoder, c, self.grid)
        self.heads = DetectionHeads(c, cfg.num_classes, cfg.decoder.num_layers)
        self.query_interaction = QueryInteraction(c, cfg.decoder, cfg.tracking)

    # ----------------------------------------------------------------------------------------------
    @property
    def device(self) -> torch.device:
        return next(self.trunk.parameters()).device

    def initial_state(self) -> TrackState:
        """The empty state to start a clip / sequence with."""
        mem = self.cfg.decoder.memory_bank_len if self.cfg.decoder.memory_bank else 0
        return TrackState.empty(self.cfg.encoder.embed_dims, self.device, mem)

    def prepare(self, frame: CooperativeFrame, state: TrackState, with_gt: bool = True) -> ModelInputs:
        """Convert a frame relative to the state's previous frame (ego motion, dt)."""
        return prepare_inputs(frame, self.cfg.classes, self.device, state.T_world_from_veh, state.timestamp,
                              self.grid, with_gt=with_gt)

    def _autocast(self):
        if not self.bf16:
            return contextlib.nullcontext()
        return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)

    def roadside_features(self, infrastructure_points: Tensor) -> list[Tensor]:
        """The roadside half of the model: the infrastructure pillar net and the shared trunk.

        Args:
            infrastructure_points: (M, 4) float32 x, y, z, intensity in the infrastructure LiDAR frame.

        Returns:
            ``trunk.num_levels`` maps (1, C, H_l, W_l), finest first, on the infrastructure pillar grid:
            what the roadside unit sends (:mod:`letvic.runtime.message`) and the vehicle half takes back as
            :attr:`ModelInputs.infrastructure_levels`.
        """
        if self.infrastructure_pillars is None:
            raise ValueError("a LET-V model (use_infrastructure False) has no roadside half")
        with self._autocast():
            return self.trunk(self.infrastructure_pillars([infrastructure_points.to(self.device)]))

    def side_features(self, inputs: ModelInputs) -> list[SideFeatures]:
        """Multi-level BEV features of each side present (vehicle first).

        When both canvases have the same shape they go through the shared trunk as one batch of 2, so
        that in training its BatchNorm normalises both sides with the same statistics - the mixture its
        running statistics hold at inference (one side per batch would normalise each with its own
        statistics in training and with the mixture at inference); that batch computes per side what
        :meth:`roadside_features` computes for the infrastructure alone. Inputs that carry
        ``infrastructure_levels`` (a message received from the roadside half, already decoded) use those in
        place of running the infrastructure side here; else a model with a codec (``cfg.message``) passes the
        infrastructure maps through its round trip (:class:`~letvic.models.codec.MessageCodec`).
        """
        eye = torch.eye(4, device=self.device)[None]
        zero = torch.zeros(1, device=self.device)
        veh_canvas = self.vehicle_pillars([inputs.vehicle_points])
        received = inputs.infrastructure_levels
        if self.infrastructure_pillars is None or not (inputs.has_infrastructure or received is not None):
            return [SideFeatures(self.trunk(veh_canvas), self.vehicle_pillars.grid, eye, zero)]
        if received is not None:
            veh_levels = self.trunk(veh_canvas)
            inf_levels = [lv.to(device=self.device, dtype=veh_levels[0].dtype) for lv in received]
        else:
            inf_canvas = self.infrastructure_pillars([inputs.infrastructure_points])
            if veh_canvas.shape == inf_canvas.shape:
                levels = self.trunk(torch.cat([veh_canvas, inf_canvas]))
                # split, not two slices: their backward adds two zero-filled copies of every level
                veh_levels, inf_levels = (list(side) for side in zip(*(lv.split(1) for lv in levels)))
            else:
                veh_levels, inf_levels = self.trunk(veh_canvas), self.trunk(inf_canvas)
            if self.message is not None:
                inf_levels = self.message(inf_levels)
        return [SideFeatures(veh_levels, self.vehicle_pillars.grid, eye, zero),
                SideFeatures(inf_levels, self.infrastructure_pillars.grid, inputs.T_inf_from_veh,
                             inputs.infrastructure_time_offset_s)]

    def encode_bev(self, inputs: ModelInputs, state: TrackState,
                   sides: list[SideFeatures] | None = None) -> Tensor:
        """(1, H * W, C) BEV of this frame; the previous BEV (detached) is used when the state has one.
        ``sides``: this frame's :meth:`side_features` when already computed."""
        use_prev = state.bev is not None and inputs.T_prev_from_curr is not None and (
            self.training or self.cfg.encoder.use_prev_bev_at_inference)
        prev = state.bev.detach() if use_prev else None
        T_prev = inputs.T_prev_from_curr if use_prev else None
        return self.encoder(sides if sides is not None else self.side_features(inputs), prev, T_prev)

    def decoder_map(self, bev: Tensor, sides: list[SideFeatures]) -> tuple[Tensor, tuple[int, int]]:
        """The map the heatmap and the decoder read, and its (rows, cols): the BEV, or with
        ``decoder.fine_bev`` the fine map of :mod:`letvic.models.fine_bev` (with the infrastructure's finest
        level too when ``decoder.fine_bev_infrastructure`` and the frame has one)."""
        if self.fine_bev is None:
            return bev, self.cfg.encoder.bev_shape
        level = sides[0].levels[0]  # the vehicle's finest FPN level, (1, C, h, w) on the BEV's range
        other = sides[1] if len(sides) > 1 else None
        return self.fine_bev(bev, self.cfg.encoder.bev_shape, level, other), tuple(level.shape[-2:])

    def _queries(self, state: TrackState, bev: Tensor,
                 bev_shape: tuple[int, int]) -> tuple[Tensor, Tensor, Tensor, HeatmapQueries | None]:
        """content, pos (1, N, C) and references (1, N, 3) of [tracks..., detect queries...], and the
        :class:`HeatmapQueries` when the detect queries come from the heatmap of ``bev`` (else None)."""
        heatmap = None
        if self.heatmap_queries is not None:
            heatmap = self.heatmap_queries(bev, bev_shape)
            content_d, pos_d, ref_d = heatmap.content, heatmap.pos, heatmap.reference
        else:
            c = self.cfg.encoder.embed_dims
            emb = self.query_embedding.weight
            pos_d, content_d = emb[:, :c][None], emb[:, c:][None]
            ref_d = torch.sigmoid(self.reference_points(pos_d))
        content = torch.cat([state.content.to(content_d.dtype), content_d], 1)
        pos = torch.cat([state.pos.to(pos_d.dtype), pos_d], 1)
        ref = torch.cat([state.reference.to(ref_d.dtype), ref_d], 1)
        return content, pos, ref, heatmap

    # ----------------------------------------------------------------------------------------------
    def step(self, frame: CooperativeFrame | ModelInputs, state: TrackState, assigner: IdentityAssigner) -> StepOutput:
        """Process one cooperative frame.

        Args:
            frame: the frame (converted with :meth:`prepare` relative to ``state``), or prepared inputs.
            state: tracks and temporal context from the previous frame (:meth:`initial_state` first).
            assigner: who decides identities - ``ClipMatcher`` (training; it also records the loss) or
                ``Lifecycle`` (inference).

        Returns:
            :class:`StepOutput`, whose ``state`` goes into the next call.
        """
        inputs = frame if isinstance(frame, ModelInputs) else self.prepare(frame, state)
        state = advance_tracks(state, inputs.dt, inputs.T_curr_from_prev, self.grid)
        n_track = len(state)
        with self._autocast():
            sides = self.side_features(inputs)
            bev = self.encode_bev(inputs, state, sides)
            dec_map, dec_shape = self.decoder_map(bev, sides)
            content, pos, ref, heatmap = self._queries(state, dec_map, dec_shape)
            dec = self.decoder(content, pos, ref, dec_map, dec_shape, self.heads)
        logits = dec.class_logits[:, 0].float()
        codes = dec.box_codes[:, 0].float()
        n = logits.shape[1]
        is_track = torch.zeros(n, dtype=torch.bool, device=self.device)
        is_track[:n_track] = True
        ids = torch.full((n,), -1, dtype=torch.long, device=self.device)
        ids[:n_track] = state.ids
        misses = torch.zeros(n, dtype=torch.long, device=self.device)
        misses[:n_track] = state.miss_counts
        probs = torch.sigmoid(logits[-1].detach())
        if heatmap is not None and self.cfg.decoder.heatmap_score:  # TransFusion: class x heatmap score
            probs = torch.cat([probs[:n_track], probs[n_track:] * heatmap.query_probabilities()])
        scores, labels = probs.max(-1) if probs.shape[1] else (probs.new_zeros(n), ids.new_zeros(n))
        boxes = decode(codes[-1])
        candidates = QueryCandidates(is_track=is_track, ids=ids, miss_counts=misses, class_logits=logits,
                                     box_codes=codes, scores=scores, labels=labels, boxes=boxes,
                                     next_id=state.next_id,
                                     heatmap_logits=None if heatmap is None else heatmap.logits.float(),
                                     heatmap_offsets=None if heatmap is None or heatmap.offsets is None
                                     else heatmap.offsets.float(),
                                     heatmap_shape=None if heatmap is None else dec_shape,
                                     anchor_xy=None if heatmap is None else
                                     normalized_to_metric(ref[0].detach().float(), self.grid)[:, :2],
                                     prior_boxes=state.boxes.detach().float(), dt=float(inputs.dt),
                                     probs=probs, prior_class_votes=state.class_votes)

        # ---- the one place where training and inference differ: who assigns identities ----
        assignment = assigner.assign(candidates, inputs.gt)
        last_ref = dec.references[-1]
        class_probs = probs
        if assignment.box_from is not None:  # refreshed tracks report (and carry on) a detect query's box
            boxes = boxes[assignment.box_from]
            class_probs = probs[assignment.box_from]
            last_ref = last_ref[:, assignment.box_from]
            candidates = replace(candidates, boxes=boxes)
        if assignment.scores is not None:  # scores confirmed by a refreshing detection
            scores = assignment.scores
            candidates = replace(candidates, scores=scores)
        if assignment.labels is not None:  # classes taken from a refreshing detection or voted
            labels = assignment.labels
            candidates = replace(candidates, labels=labels)
        if assignment.velocity is not None:  # velocities filtered from the tracks' motion
            boxes = torch.cat([boxes[:, :7], assignment.velocity.to(boxes.dtype)], dim=1)
            candidates = replace(candidates, boxes=boxes)

        memory = empty = None
        if self.query_interaction.memory_bank is not None:
            mem_len = self.cfg.decoder.memory_bank_len
            memory = torch.zeros(1, n, mem_len, self.cfg.encoder.embed_dims, device=self.device)
            empty = torch.ones(n, mem_len, dtype=torch.bool, device=self.device)
            if n_track:
                memory[:, :n_track] = state.memory.to(memory.dtype)
                empty[:n_track] = state.memory_mask
        with self._autocast():
            new_state = self.query_interaction(dec.hidden[-1], pos, last_ref, candidates, assignment,
                                               memory, empty)
        new_state = replace(new_state, content=new_state.content.float(), pos=new_state.pos.float(),
                            reference=new_state.reference.float(),
                            memory=None if new_state.memory is None else new_state.memory.float(),
                            bev=bev.detach().float(), T_world_from_veh=inputs.T_world_from_veh,
                            timestamp=inputs.timestamp)
        return StepOutput(class_logits=logits, box_codes=codes, references=dec.references[:, 0].float(),
                          query_ids=assignment.ids, is_track=is_track, scores=scores, labels=labels, boxes=boxes,
                          class_probs=class_probs, report=assignment.report, assignment=assignment, state=new_state,
                          bev=bev.float())
