"""Inference track lifecycle: birth, miss counting, death and reporting by score thresholds.

Released values (TrackingConfig): a detect query is born as a track when its score >= 0.4; a live
track scoring below 0.35 counts a miss (a score >= 0.35 resets the count); it dies after 5
consecutive misses; reported tracks are live ones scoring >= 0.35. This is the inference-time
identity assigner of :meth:`letvic.models.letvic.LETVIC.step` (training uses the ClipMatcher).

With ``TrackingConfig.duplicate_radius`` > 0 (not in the release; the ``small`` preset's choice) the
live tracks and the births are de-duplicated by centre distance (:mod:`letvic.models.duplicates`),
live tracks first: a detect query is not born on top of a live track or of a better birth, and the
weaker of two live tracks on one object ends.

With ``TrackingConfig.refresh_radius`` > 0 (not in the release) a track takes the box of the
nearest detect query of its class scoring >= ``miss_score`` within ``refresh_radius x sqrt(l x w)`` of
the track's box, but at least ``refresh_min_m`` metres (greedy, best-scoring tracks first, one detect
query per track), and that detect query is not born. The track keeps its identity and content; its
reported box and the reference it carries into the next frame are the detect query's. With
``refresh_score`` its score (for misses, reporting and the results file) becomes the larger of its own
and the detect query's: the fresh detection confirms the track, so a track query whose own score sags
is not left to die (or to linger unreported) while a new identity is born on its object. With
``refresh_class`` the refresh takes the nearest detect query of any class and the track reports the
detection's class: a carried query's class can flip (a bicycle's track query read as a traffic cone)
while the heatmap-born detection on the same object is classified afresh. Why the refresh: a track
query's reference is advanced by its predicted velocity and the decoder barely re-localises it, so its
centre error grows from frame to frame (docs/training.md "Track-query drift"), while a heatmap-born
detect query is placed afresh every frame from the sub-cell offset. With ``refresh_from_motion`` the gate is
centred on the track's previous box advanced by its velocity (``QueryCandidates.prior_boxes``) instead of
its query's box: a track query can jump to a neighbour (the val rider of session 12: 5 m, onto a pedestrian),
and the jump then takes the neighbour's detection while the rider's own is born as a new identity.

With ``TrackingConfig.velocity_gain`` g > 0 (not in the release) a carried track's velocity is filtered
from its motion: v <- v + g x (v_measured - v), where v_measured is this frame's box centre (refreshed or
not) minus the previous frame's box centre moved by the ego motion, over ``dt``, its magnitude capped at
``MAX_MEASURED_SPEED``. A newborn track keeps the head's velocity. Why: the velocity head learns little on
short CPU schedules (docs/training.md), and the velocity is what advances a track's reference into the
next frame as well as what the results file reports (AVE).

With ``TrackingConfig.coasting_report_score`` c > 0 (not in the release; meant with the refresh) a live
track that no detect query refreshed this frame - a coasting track, carried by its query alone - is
reported only when its own score is >= c (it stays alive by the miss rule as before): tracking-by-detection
reports only tracks matched to a detection in the frame, and a coasting track's drifting box is both a
false positive and a miss of its object.

With ``TrackingConfig.class_vote_decay`` d > 0 (not in the release) each query carries class evidence
``votes = p + d x votes_prev`` - p (K,) the class probabilities of the box it reports (a refreshed track's:
its detection's), ``votes_prev`` the track's evidence of the previous frame (none for a detect query) - and
reports ``argmax(votes)``. Why: an uncertain object's per-frame class flips (the val rider of session 12:
bicycle, car, traffic cone, bicycle ... over consecutive frames), and the evaluation scores each class
apart, so every flip ends one class's track and starts another's; tracking-by-detection, which tracks each
class on its own, does not flip. The score (births, misses, reporting) stays the frame's max probability.
"""

from __future__ import annotations

import torch

from letvic.models.config import TrackingConfig
from letvic.models.duplicates import suppress_duplicates
from letvic.models.track_state import IdentityAssignment, QueryCandidates

#: measured speeds (m/s) are capped at this before filtering: a refresh that jumps to a neighbour must
#: not fling a track's reference across the map
MAX_MEASURED_SPEED = 40.0


class Lifecycle:
    """Assigns track ids at inference from scores alone (no ground truth)."""

    def __init__(self, cfg: TrackingConfig) -> None:
        self.cfg = cfg

    def assign(self, candidates: QueryCandidates, gt: object = None) -> IdentityAssignment:
        """Birth / miss / death for N queries; ``gt`` is ignored (present for a common signature)."""
        cfg = self.cfg
        scores = candidates.scores.detach()
        is_track = candidates.is_track
        ids = candidates.ids.clone()
        misses = candidates.miss_counts.clone()
        born = ~is_track & (scores >= cfg.birth_score)
        alive_track = is_track & (_missed(scores, is_track, misses, cfg.miss_score) < cfg.max_misses)
        box_from = None
        refreshed = torch.zeros_like(is_track)
        boxes, labels = candidates.boxes, candidates.labels
        if cfg.refresh_radius > 0:
            # with refresh_score a refreshed track cannot miss, so every track may take a detection
            box_from = refresh_sources(candidates, is_track if cfg.refresh_score else alive_track,
                                       cfg.refresh_radius, cfg.refresh_min_score or cfg.miss_score, cfg.refresh_min_m,
                                       any_class=cfg.refresh_class, from_motion=cfg.refresh_from_motion)
            refreshed = box_from != torch.arange(len(box_from), device=box_from.device)
            born[box_from[refreshed]] = False
            boxes = boxes[box_from]
            if cfg.refresh_score:  # the detect query's confirmation counts for the track
                scores = torch.where(refreshed, torch.maximum(scores, scores[box_from]), scores)
            if cfg.refresh_class:  # the fresh detection's class, not the carried query's
                labels = labels[box_from]
        # tracks: count misses, die after max_misses consecutive ones
        misses = _missed(scores, is_track, misses, cfg.miss_score)
        alive_track = is_track & (misses < cfg.max_misses)
        if cfg.duplicate_radius > 0:
            cand = (alive_track | born).nonzero().flatten()
            unique = suppress_duplicates(boxes[cand], labels[cand], scores[cand],
                                         cfg.duplicate_radius, priority=is_track[cand],
                                         min_radius_m=cfg.duplicate_min_m)
            dropped = cand[~unique]
            born[dropped] = False
            alive_track[dropped] = False
        votes = None
        if cfg.class_vote_decay > 0 and candidates.probs is not None:
            votes = class_votes(candidates, box_from, cfg.class_vote_decay)
            labels = votes.argmax(-1)
        velocity = None
        if cfg.velocity_gain > 0:
            velocity = filtered_velocity(candidates, boxes, cfg.velocity_gain)
        n_born = int(born.sum())
        ids[born] = torch.arange(candidates.next_id, candidates.next_id + n_born, device=ids.device, dtype=ids.dtype)
        ids[~is_track & ~born] = -1
        misses[~is_track] = 0
        keep = alive_track | born
        report = keep & (scores >= cfg.report_score)
        if cfg.coasting_report_score > 0:  # a track no detection confirmed this frame needs more to be reported
            coasting = is_track & ~refreshed
            report &= ~coasting | (candidates.scores >= cfg.coasting_report_score)
        ids[is_track & ~alive_track] = -1
        return IdentityAssignment(ids=ids, keep=keep, miss_counts=misses, report=report,
                                  next_id=candidates.next_id + n_born, box_from=box_from,
                                  scores=scores if cfg.refresh_score and box_from is not None else None,
                                  labels=labels if votes is not None or (cfg.refresh_class and box_from is not None)
                                  else None,
                                  velocity=velocity, class_votes=votes)


def class_votes(candidates: QueryCandidates, box_from: torch.Tensor | None, decay: float) -> torch.Tensor:
    """(N, K) the queries' class evidence after this frame: the class probabilities of the box each reports
    (``box_from``'s query's; its own where None) plus, for the T incoming tracks, ``decay`` x their evidence
    of the previous frame (``candidates.prior_class_votes``, (T, K); none: nothing added)."""
    probs = candidates.probs.detach().float()
    votes = (probs if box_from is None else probs[box_from]).clone()
    prior = candidates.prior_class_votes
    if prior is not None and prior.shape[0] > 0:
        votes[: prior.shape[0]] += decay * prior.to(votes)
    return votes


def filtered_velocity(candidates: QueryCandidates, boxes: torch.Tensor, gain: float) -> torch.Tensor | None:
    """(N, 2) m/s: ``boxes``' velocities, those of the T incoming tracks moved toward their measured
    motion by ``gain`` (the module docstring), or None where nothing can be measured (no tracks, no
    previous boxes, ``dt`` <= 0).

    Args:
        candidates: this frame's queries; its ``prior_boxes`` (T, 9) and ``dt`` give the motion.
        boxes: (N, 9) the boxes the queries report (after any refresh), vehicle frame.
        gain: the filter's gain in (0, 1].
    """
    prior = candidates.prior_boxes
    n_track = 0 if prior is None else prior.shape[0]
    if n_track == 0 or candidates.dt <= 0:
        return None
    velocity = boxes[:, 7:9].detach().clone()
    measured = (boxes[:n_track, :2].detach() - prior[:, :2]) / candidates.dt
    speed = measured.norm(dim=-1, keepdim=True)
    measured = measured * (MAX_MEASURED_SPEED / speed.clamp_min(MAX_MEASURED_SPEED))
    old = prior[:, 7:9]
    velocity[:n_track] = old + gain * (measured - old)
    return velocity


def _missed(scores: torch.Tensor, is_track: torch.Tensor, misses: torch.Tensor, miss_score: float) -> torch.Tensor:
    """(N,) long miss counts after this frame: +1 for a track scoring below ``miss_score``, 0 for one at
    or above it (and for detect queries' unchanged entries)."""
    low = scores < miss_score
    return torch.where(is_track & low, misses + 1, torch.where(is_track, torch.zeros_like(misses), misses))


def refresh_sources(candidates: QueryCandidates, tracks_mask: torch.Tensor, radius_factor: float,
                    min_score: float, min_radius_m: float = 0.0, any_class: bool = False,
                    from_motion: bool = False) -> torch.Tensor:
    """(N,) long: the query whose box each query reports - itself, or for a track of ``tracks_mask``
    the nearest detect query of its class (of any class with ``any_class``) scoring >= ``min_score``
    within ``max(radius_factor x sqrt(l x w), min_radius_m)`` metres of the track's box (with
    ``from_motion``: of its previous box advanced by its velocity x ``dt``, where the candidates carry one).

    Greedy over the tracks, best score first; each detect query refreshes at most one track.
    """
    n = len(candidates)
    source = torch.arange(n, device=candidates.scores.device)
    tracks = tracks_mask.nonzero().flatten()
    dets = (~candidates.is_track & (candidates.scores >= min_score)).nonzero().flatten()
    if tracks.numel() == 0 or dets.numel() == 0:
        return source
    tracks = tracks[torch.argsort(candidates.scores[tracks].detach(), descending=True)]
    boxes = candidates.boxes.detach().float()
    centres = boxes[:, :2]
    prior = candidates.prior_boxes
    if from_motion and prior is not None and prior.shape[0] > 0:
        centres = centres.clone()
        centres[: prior.shape[0]] = prior[:, :2].float() + prior[:, 7:9].float() * candidates.dt
    d = torch.cdist(centres[tracks], centres[dets])  # (T, D) metres
    size = (boxes[tracks, 3].clamp_min(0) * boxes[tracks, 4].clamp_min(0)).sqrt()
    gate = (radius_factor * size).clamp_min(min_radius_m)
    ok = d < gate[:, None]
    if not any_class:
        ok &= candidates.labels[tracks, None] == candidates.labels[None, dets]
    d = torch.where(ok, d, torch.full_like(d, float("inf"))).cpu()
    for i in range(tracks.numel()):
        j = int(torch.argmin(d[i]))
        if torch.isfinite(d[i, j]):
            source[tracks[i]] = dets[j]
            d[:, j] = float("inf")
    return source
