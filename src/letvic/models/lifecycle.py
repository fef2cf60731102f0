"""Inference track lifecycle: birth, miss counting, death and reporting by score thresholds.

Released values (TrackingConfig): a detect query is born as a track when its score >= 0.4; a live
track scoring below 0.35 counts a miss (a score >= 0.35 resets the count); it dies after 5
consecutive misses; reported tracks are live ones scoring >= 0.35. This is the inference-time
identity assigner of :meth:`letvic.models.letvic.LETVIC.step` (training uses the ClipMatcher).

With ``TrackingConfig.duplicate_radius`` > 0 (not in the release; the ``small`` preset's choice) the
live tracks and the births are de-duplicated by centre distance (:mod:`letvic.models.duplicates`),
live tracks first: a detect query is not born on top of a live track or of a better birth, and the
weaker of two live tracks on one object ends.
"""

from __future__ import annotations

import torch

from letvic.models.config import TrackingConfig
from letvic.models.duplicates import suppress_duplicates
from letvic.models.track_state import IdentityAssignment, QueryCandidates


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
        # tracks: count misses, die after max_misses consecutive ones
        low = scores < cfg.miss_score
        misses = torch.where(is_track & low, misses + 1, torch.where(is_track, torch.zeros_like(misses), misses))
        alive_track = is_track & (misses < cfg.max_misses)
        # detect queries: birth
        born = ~is_track & (scores >= cfg.birth_score)
        if cfg.duplicate_radius > 0:
            cand = (alive_track | born).nonzero().flatten()
            unique = suppress_duplicates(candidates.boxes[cand], candidates.labels[cand], scores[cand],
                                         cfg.duplicate_radius, priority=is_track[cand])
            dropped = cand[~unique]
            born[dropped] = False
            alive_track[dropped] = False
        n_born = int(born.sum())
        ids[born] = torch.arange(candidates.next_id, candidates.next_id + n_born, device=ids.device, dtype=ids.dtype)
        ids[~is_track & ~born] = -1
        misses[~is_track] = 0
        keep = alive_track | born
        report = keep & (scores >= cfg.report_score)
        ids[is_track & ~alive_track] = -1
        return IdentityAssignment(ids=ids, keep=keep, miss_counts=misses, report=report,
                                  next_id=candidates.next_id + n_born)
