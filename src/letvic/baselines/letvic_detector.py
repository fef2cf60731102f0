"""LET-VIC as a per-frame detector for tracking by detection: its own detections, tracked by AB3DMOT.

:class:`LETVICDetector` wraps a trained :class:`~letvic.models.letvic.LETVIC` (or LET-V) as a
:class:`letvic.baselines.pipeline.FrameDetector`. It runs the model exactly as
:func:`letvic.engine.inference.track_dataset` does - one track state through a sequence, each frame
``model.step(frame, state, Lifecycle(cfg.tracking))`` without gradients - and returns, per frame, the
same detections that ``track_dataset`` writes into its detection results file
(:meth:`~letvic.models.letvic.StepOutput.detections` with the model's classes, the minimum score,
the box cap and ``cfg.tracking.duplicate_radius``). The model's own track ids are dropped:
:func:`letvic.baselines.pipeline.detect_and_track` gives the detections to AB3DMOT, so that
"LET-VIC detections + AB3DMOT" has LET-VIC's detection quality (its detection file, hence its mAP,
is LET-VIC's) with AB3DMOT's association.

The model's state still carries its track queries from frame to frame: the detections are those of
the end-to-end model as it runs (its track queries included), not of a model restarted every frame.
"""

from __future__ import annotations

import torch
from torch import nn

from letvic.data.objects import Detections
from letvic.data.structures import CooperativeFrame
from letvic.engine.inference import DEFAULT_MAX_DETECTIONS, DEFAULT_MIN_DETECTION_SCORE
from letvic.models.letvic import LETVIC
from letvic.models.lifecycle import Lifecycle
from letvic.models.track_state import TrackState


class LETVICDetector(nn.Module):
    """A LET-VIC model seen as a per-frame detector (a ``FrameDetector``; see the module docstring).

    A module only so that ``parameters()``, ``to()`` and ``eval()`` reach the wrapped model; it adds
    no weights of its own.

    Args:
        model: the trained model (LET-VIC, or LET-V with ``cfg.use_infrastructure`` False).
        min_score: detections scoring below this are dropped (class probability in [0, 1]; default
            the detection file's, :data:`letvic.engine.inference.DEFAULT_MIN_DETECTION_SCORE`).
        max_boxes: at most this many detections per frame, best scores kept (default
            :data:`letvic.engine.inference.DEFAULT_MAX_DETECTIONS`).

    Attributes:
        model: the wrapped model. min_score, max_boxes: as given.
        state: the track state the next frame is stepped from (reset by :meth:`reset`).
    """

    def __init__(self, model: LETVIC, min_score: float = DEFAULT_MIN_DETECTION_SCORE,
                 max_boxes: int = DEFAULT_MAX_DETECTIONS) -> None:
        super().__init__()
        self.model = model
        self.min_score = float(min_score)
        self.max_boxes = int(max_boxes)
        self.state: TrackState = model.initial_state()
        self._lifecycle = Lifecycle(model.cfg.tracking)

    @property
    def classes(self) -> tuple[str, ...]:
        """The model's class names (index order of its labels)."""
        return self.model.cfg.classes

    def reset(self) -> None:
        """Start a sequence: an empty track state, and the life cycle of the model's current
        ``cfg.tracking`` (so ``tracking.*`` overrides applied after construction count)."""
        self.state = self.model.initial_state()
        self._lifecycle = Lifecycle(self.model.cfg.tracking)

    def vehicle_only(self, frame: CooperativeFrame) -> bool:
        """True when ``frame`` runs on the vehicle sweep alone: no infrastructure sweep, or LET-V."""
        return frame.infrastructure is None or not self.model.cfg.use_infrastructure

    @torch.no_grad()
    def detect(self, frame: CooperativeFrame) -> Detections:
        """Step the model over ``frame`` (the next frame of the current sequence, in time order) and
        return its detections in the vehicle LiDAR frame (metres, radians; scores in [0, 1])."""
        out = self.model.step(frame, self.state, self._lifecycle)
        self.state = out.state
        cfg = self.model.cfg
        return out.detections(cfg.classes, self.min_score, self.max_boxes, cfg.tracking.duplicate_radius,
                              cfg.tracking.detection_classes, cfg.tracking.duplicate_min_m)
