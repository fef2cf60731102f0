"""The vehicle half driven frame by frame: one track state per sequence, the score lifecycle, results entries.

:class:`VehicleTracker` is what ``letvic vehicle`` runs at each of its frames, and what the equivalence
test drives next to ``letvic track`` (:func:`letvic.engine.inference.track_dataset`): the same
:meth:`LETVIC.step`, the same :class:`~letvic.models.lifecycle.Lifecycle`, the same results entries
(:func:`letvic.engine.inference.frame_predictions`); the state restarts when the sequence id changes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch

from letvic.data.structures import AgentFrame
from letvic.engine.inference import frame_predictions
from letvic.eval.results import FramePredictions
from letvic.models.letvic import LETVIC
from letvic.models.lifecycle import Lifecycle
from letvic.runtime.split import RoadsideFeatures, vehicle_inputs


@dataclass
class TrackedFrame:
    """One vehicle frame's outcome.

    Attributes:
        tracking, detection: its entries of the two results files.
        capped: it reported more tracks than a results file may hold (the best were kept).
        fused: roadside features were used (False: vehicle-only).
        seconds: wall time of the model step.
    """

    tracking: FramePredictions
    detection: FramePredictions
    capped: bool
    fused: bool
    seconds: float


class VehicleTracker:
    """``LETVIC.step`` with the inference lifecycle over a stream of vehicle sweeps (sequence by sequence).

    Args:
        model: the trained model (put in eval mode).
    """

    def __init__(self, model: LETVIC) -> None:
        self.model = model.eval()
        self.lifecycle = Lifecycle(model.cfg.tracking)
        self.sequence_id: str | None = None
        self.state = model.initial_state()

    @torch.no_grad()
    def step(self, vehicle: AgentFrame, received: RoadsideFeatures | None,
             system_error_offset: tuple[float, float] = (0.0, 0.0)) -> TrackedFrame:
        """Track one vehicle sweep with ``received`` roadside features (None: vehicle-only)."""
        if vehicle.sequence_id != self.sequence_id:
            self.sequence_id, self.state = vehicle.sequence_id, self.model.initial_state()
        t0 = time.perf_counter()
        inputs = vehicle_inputs(self.model, vehicle, self.state, received, system_error_offset)
        out = self.model.step(inputs, self.state, self.lifecycle)
        self.state = out.state
        tracking, detection, capped = frame_predictions(self.model, out, vehicle.frame_id, vehicle.T_world_from_lidar)
        return TrackedFrame(tracking, detection, capped, received is not None and self.model.cfg.use_infrastructure,
                            time.perf_counter() - t0)
