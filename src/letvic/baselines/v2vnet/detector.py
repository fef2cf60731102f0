"""V2VNet (Wang et al., ECCV 2020) as a per-frame detector on the PointPillars pieces (OpenCOOD's
``point_pillar_v2vnet`` form).

Each side: its own :class:`~letvic.models.pillars.PillarEncoder` (one instance per agent role), the
shared :class:`~letvic.models.trunk.BEVTrunk` (finest level, head grid), a shared stride-2 Conv3x3
+ BN + ReLU to the node state (``state_channels`` on half the head grid; OpenCOOD's shrink header).
The infrastructure's state is the :class:`~.message.V2VNetMessage`. The graph (vehicle and
infrastructure nodes, poses from ``T_inf_from_veh``) runs :class:`~.message_passing.MessagePassing`;
the vehicle node's final state is upsampled (ConvTranspose stride 2 + BN + ReLU) to the head grid,
concatenated with the vehicle's own trunk map and mixed by a 1x1 convolution (OpenCOOD's per-pixel
output layer) before PointPillars' head.

Latency: as OpenCOOD's V2VNet (the form the LET-VIC paper's tracking-by-detection baselines take),
no delay input and no compensation: the delayed infrastructure state is warped with the
``T_inf_from_veh`` of its own sweep time. A frame without an infrastructure sweep is a graph of one
node (``vehicle_only``).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from letvic.baselines.fused_detector import FusedMapDetector
from letvic.baselines.pointpillars.detector import head_grid
from letvic.baselines.v2vnet.config import V2VNetConfig
from letvic.baselines.v2vnet.message import V2VNetMessage
from letvic.baselines.v2vnet.message_passing import GraphNode, MessagePassing
from letvic.models.inputs import ModelInputs
from letvic.models.pillars import PillarEncoder
from letvic.models.trunk import BEVTrunk


class V2VNet(FusedMapDetector):
    """V2VNet (see the module docstring).

    Attributes:
        last_message: the message used in the last frame at inference (None when that frame had no
            infrastructure sweep).
    """

    def __init__(self, cfg: V2VNetConfig) -> None:
        super().__init__(cfg.detector)
        self.cfg = cfg
        d = cfg.detector
        c, s = d.trunk.fpn_channels, cfg.state_channels
        self.vehicle_pillars = PillarEncoder(d.vehicle_pillars)
        self.infrastructure_pillars = PillarEncoder(d.infrastructure_pillars)
        self.trunk = BEVTrunk(d.trunk, d.vehicle_pillars.out_channels)
        self.shrink = nn.Sequential(nn.Conv2d(c, s, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(s),
                                    nn.ReLU(inplace=True))
        self.graph = MessagePassing(s, cfg.rounds, cfg.aggregation, cfg.kernel)
        self.expand = nn.Sequential(nn.ConvTranspose2d(s, c, 4, stride=2, padding=1, bias=False), nn.BatchNorm2d(c),
                                    nn.ReLU(inplace=True))
        self.output = nn.Conv2d(2 * c, c, 1)
        self.vehicle_state_grid = head_grid(d.vehicle_pillars.grid, 2 * d.head_stride)
        self.infrastructure_state_grid = head_grid(d.infrastructure_pillars.grid, 2 * d.head_stride)
        self.last_message: V2VNetMessage | None = None

    def _maps(self, inputs: ModelInputs) -> tuple[Tensor, Tensor | None]:
        """Finest trunk level (1, C, H, W) of the vehicle sweep and of the infrastructure sweep (None without
        one); same-shaped canvases go through the shared trunk as one batch (one BatchNorm statistic)."""
        veh = self.vehicle_pillars([inputs.vehicle_points])
        if inputs.infrastructure_points is None:
            return self.trunk(veh)[0], None
        inf = self.infrastructure_pillars([inputs.infrastructure_points])
        if veh.shape == inf.shape:
            both = self.trunk(torch.cat([veh, inf]))[0]
            return both[:1], both[1:]
        return self.trunk(veh)[0], self.trunk(inf)[0]

    def fused_map(self, inputs: ModelInputs) -> Tensor:
        if not self.training:
            self.last_message = None
        veh_map, inf_map = self._maps(inputs)
        eye = torch.eye(4, dtype=torch.float64, device=veh_map.device)[None]
        nodes = [GraphNode(self.shrink(veh_map), self.vehicle_state_grid, eye)]
        if inf_map is not None:
            t_inf = float(inputs.timestamp - float(inputs.infrastructure_time_offset_s[0]))
            message = V2VNetMessage(self.shrink(inf_map), t_inf)
            if not self.training:
                self.last_message = message
            T_veh_from_inf = torch.linalg.inv(inputs.T_inf_from_veh.double().reshape(1, 4, 4))
            nodes.append(GraphNode(message.state, self.infrastructure_state_grid, T_veh_from_inf))
        ego = self.graph(nodes)[0]
        return self.output(torch.cat([veh_map, self.expand(ego)], 1))

    def reset(self) -> None:
        """Start of a sequence (stateless across frames; forgets the last message)."""
        self.last_message = None
