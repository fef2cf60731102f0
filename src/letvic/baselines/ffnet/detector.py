"""FFNet (Yu et al., NeurIPS 2023) as a per-frame detector: per-side PointPillars encoders, the
compressed infrastructure map, feature-flow prediction to the vehicle's time, warp + concat + conv
fusion, PointPillars' anchor head.

Infrastructure side (per received sweep t1): :class:`~.side_encoder.SideEncoder` -> map F(t1) ->
:class:`~.compressor.MapCompressor` encoder -> latent map; with a trained flow generator (stage
FLOW) and the previous infrastructure sweep t0 (kept from the frame before: the roadside unit has
its own past sweeps) also :class:`~.flow.FlowGenerator` -> latent flow. The two latents are the
:class:`~.message.FFNetMessage`. Vehicle side: decode the map (and the flow), extrapolate to the
vehicle's time (``F(t1) + flow x (t_v - t1) / (t1 - t0)``), warp into the vehicle grid by
``T_inf_from_veh`` (:func:`letvic.baselines.pointpillars.fusion.warp_to_grid`), fuse with the
vehicle map (:class:`~.fusion.FlowFusion`), then the head. Without an infrastructure sweep the
vehicle map alone goes through the same fusion (zeros for the infrastructure; ``vehicle_only``).

Training: stage FUSION learns everything but the flow generator from the labels (the latent map
included, at whatever latency the clip draws); stage FLOW freezes all of that (no gradients,
BatchNorm statistics fixed) and learns the flow generator alone, self-supervised
(:mod:`.training`).
"""

from __future__ import annotations

from torch import Tensor

from letvic.baselines.ffnet.compressor import MapCompressor
from letvic.baselines.ffnet.config import FFNetConfig, FFNetStage
from letvic.baselines.ffnet.flow import FlowGenerator, extrapolate
from letvic.baselines.ffnet.fusion import FlowFusion
from letvic.baselines.ffnet.message import FFNetMessage
from letvic.baselines.ffnet.side_encoder import SideEncoder
from letvic.baselines.fused_detector import FusedMapDetector
from letvic.baselines.pointpillars.fusion import warp_to_grid
from letvic.models.inputs import ModelInputs


class FFNet(FusedMapDetector):
    """FFNet (see the module docstring).

    Attributes:
        last_message: the message fused in the last frame at inference (for the cost table's bytes;
            None when that frame had no infrastructure sweep).
    """

    def __init__(self, cfg: FFNetConfig) -> None:
        super().__init__(cfg.detector)
        self.cfg = cfg
        d = cfg.detector
        channels = d.trunk.fpn_channels
        self.vehicle = SideEncoder(d.vehicle_pillars, d.trunk)
        self.infrastructure = SideEncoder(d.infrastructure_pillars, d.trunk)
        self.compressor = MapCompressor(channels, cfg.compressor)
        self.flow = FlowGenerator(d.infrastructure_pillars.out_channels, d.trunk, cfg.compressor)
        self.fusion = FlowFusion(channels)
        self._history: list[tuple[float, Tensor]] = []  # (t, canvas) of the last distinct infrastructure sweeps
        self.last_message: FFNetMessage | None = None
        if cfg.stage is FFNetStage.FLOW:
            for name, p in self.named_parameters():
                p.requires_grad_(name.startswith("flow."))

    @property
    def predicts_flow(self) -> bool:
        """Whether the flow generator is trained and used (stage FLOW)."""
        return self.cfg.stage is FFNetStage.FLOW

    def train(self, mode: bool = True) -> FFNet:
        """In stage FLOW only the flow generator is in training mode (the rest keeps its statistics)."""
        super().train(mode)
        if mode and self.predicts_flow:
            for name, module in self.named_children():
                if name != "flow":
                    module.eval()
        return self

    # ------------------------------------------------------------------ infrastructure side
    def infrastructure_map(self, canvas: Tensor) -> Tensor:
        """(B, C_p, H_c, W_c) infrastructure canvas -> (B, C, H, W) map as the vehicle decodes it
        (encoder and decoder applied: what stage 2 predicts and is scored against)."""
        return self.compressor.decode(self.compressor.encode(self.infrastructure.features(canvas)))

    def infrastructure_message(self, canvas_t1: Tensor, t1: float,
                               previous: tuple[float, Tensor] | None) -> FFNetMessage:
        """The message of the sweep at ``t1`` (its canvas (1, C_p, H_c, W_c)); ``previous`` = (t0, canvas)
        of the sweep before, used for the flow in stage FLOW."""
        latent = self.compressor.encode(self.infrastructure.features(canvas_t1))
        if not self.predicts_flow or previous is None:
            return FFNetMessage(latent, None, t1)
        t0, canvas_t0 = previous
        return FFNetMessage(latent, self.flow(canvas_t0, canvas_t1), t1, t1 - t0)

    def _previous_sweep(self, t1: float) -> tuple[float, Tensor] | None:
        """The latest remembered sweep before ``t1`` within ``max_pair_gap_s``, or None."""
        earlier = [(t, c) for t, c in self._history if 0 < t1 - t <= self.cfg.max_pair_gap_s]
        return max(earlier, key=lambda tc: tc[0]) if earlier else None

    def _remember(self, t1: float, canvas: Tensor) -> None:
        if all(abs(t - t1) > 1e-6 for t, _ in self._history):
            self._history = sorted(self._history + [(t1, canvas.detach())], key=lambda tc: tc[0])[-2:]

    # ------------------------------------------------------------------ vehicle side
    def receive(self, message: FFNetMessage, vehicle_map: Tensor, T_inf_from_veh: Tensor, t_vehicle: float) -> Tensor:
        """The fused (1, C, H, W) vehicle-grid map from the vehicle's map and a message (see module docstring)."""
        inf = self.compressor.decode(message.latent_map)
        if message.latent_flow is not None and message.pair_gap_s > 0:
            ratio = min(max((t_vehicle - message.timestamp) / message.pair_gap_s, 0.0), self.cfg.max_flow_ratio)
            inf = extrapolate(inf, self.flow.decode(message.latent_flow), ratio)
        warped, coverage = warp_to_grid(inf, self.infrastructure_grid, self.vehicle_grid, T_inf_from_veh)
        return self.fusion(vehicle_map, warped, coverage)

    def fused_map(self, inputs: ModelInputs) -> Tensor:
        if not self.training:
            self.last_message = None
        veh = self.vehicle(inputs.vehicle_points)
        if inputs.infrastructure_points is None:
            return self.fusion(veh, None, None)
        t1 = float(inputs.timestamp - float(inputs.infrastructure_time_offset_s[0]))
        canvas = self.infrastructure.canvas(inputs.infrastructure_points)
        previous = None if self.training else self._previous_sweep(t1)
        message = self.infrastructure_message(canvas, t1, previous)
        if not self.training:
            self._remember(t1, canvas)
            self.last_message = message
        return self.receive(message, veh, inputs.T_inf_from_veh, float(inputs.timestamp))

    def reset(self) -> None:
        """Start of a sequence: forget the infrastructure sweeps of the previous one."""
        self._history = []
        self.last_message = None
