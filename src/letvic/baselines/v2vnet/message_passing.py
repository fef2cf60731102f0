"""V2VNet's spatially aware graph message passing over the agents' BEV node states.

Every agent is a node with a state on its own BEV grid. In each round, every node i receives from
every node j (itself included): j's state warped into i's grid by the relative pose
(:func:`letvic.baselines.pointpillars.fusion.warp_to_grid` with ``T_j_from_i``, zeros and a zero
mask outside j's range), concatenated with i's state and passed through the message CNN
(Conv3x3 2C -> C + ReLU), times the mask. The messages of a cell are aggregated over the senders
that cover it (masked mean, or masked maximum), and the node is updated by a ConvGRU with input
``[h_i, aggregate]``. All nodes update in parallel; after the rounds the receiver's state is read.
A graph with one node (no infrastructure sweep) runs the same rounds on the vehicle alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from letvic.baselines.pointpillars.fusion import warp_to_grid
from letvic.baselines.v2vnet.config import Aggregation
from letvic.baselines.v2vnet.convgru import ConvGRUCell
from letvic.geometry.bev_grid import BEVGrid


@dataclass
class GraphNode:
    """One agent: its state (1, C, H, W) on ``grid`` (metres, its own frame), and ``T_common_from_node``
    (1, 4, 4), the node's frame in any frame common to the graph (the receiver's LiDAR frame here);
    only the relative poses ``T_j_from_i`` are used."""

    state: Tensor
    grid: BEVGrid
    T_common_from_node: Tensor


def relative_pose(sender: GraphNode, receiver: GraphNode) -> Tensor:
    """(1, 4, 4) ``T_sender_from_receiver`` (float64)."""
    return torch.linalg.inv(sender.T_common_from_node.double()) @ receiver.T_common_from_node.double()


class MessagePassing(nn.Module):
    """``forward(nodes) -> list of updated states`` after ``rounds`` rounds (see the module docstring)."""

    def __init__(self, channels: int, rounds: int, aggregation: Aggregation, kernel: int = 3) -> None:
        super().__init__()
        self.rounds = rounds
        self.aggregation = aggregation
        self.message = nn.Sequential(nn.Conv2d(2 * channels, channels, kernel, padding=kernel // 2), nn.ReLU())
        self.update = ConvGRUCell(2 * channels, channels, kernel)

    def forward(self, nodes: list[GraphNode]) -> list[Tensor]:
        states = [n.state for n in nodes]
        poses = [[relative_pose(s, r) for s in nodes] for r in nodes]  # poses[i][j] = T_j_from_i
        for _ in range(self.rounds):
            new = []
            for i, receiver in enumerate(nodes):
                messages, masks = [], []
                for j, sender in enumerate(nodes):
                    if i == j:
                        warped, mask = states[j], torch.ones_like(states[j][:, :1])
                    else:
                        warped, mask = warp_to_grid(states[j], sender.grid, receiver.grid, poses[i][j])
                    messages.append(self.message(torch.cat([states[i], warped], 1)) * mask)
                    masks.append(mask)
                m, k = torch.stack(messages), torch.stack(masks)  # (N, B, C, H, W), (N, B, 1, H, W)
                if self.aggregation is Aggregation.MEAN:
                    agg = m.sum(0) / k.sum(0).clamp_min(1.0)
                else:
                    agg = torch.where(k > 0, m, torch.full_like(m, -1e4)).amax(0).clamp_min(0.0)
                new.append(self.update(torch.cat([states[i], agg], 1), states[i]))
            states = new
        return states
