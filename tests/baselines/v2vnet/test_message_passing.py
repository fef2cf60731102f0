"""V2VNet's graph: a sender's state lands in the receiver's grid where the relative pose puts it; masked
aggregation; the ConvGRU update."""

import math

import numpy as np
import pytest
import torch

from letvic.baselines.pointpillars.fusion import warp_to_grid
from letvic.baselines.v2vnet.config import Aggregation
from letvic.baselines.v2vnet.convgru import ConvGRUCell
from letvic.baselines.v2vnet.message_passing import GraphNode, MessagePassing, relative_pose
from letvic.geometry.bev_grid import BEVGrid
from letvic.geometry.transforms import make_transform, rotation_z


def grid(x0: float, y0: float, size: float = 32.0, cell: float = 2.0) -> BEVGrid:
    return BEVGrid.from_range((x0, y0, -5.0, x0 + size, y0 + size, 3.0), (cell, cell))


def pose(yaw: float, x: float, y: float) -> torch.Tensor:
    return torch.as_tensor(make_transform(rotation_z(yaw), [x, y, 0.0]), dtype=torch.float64)[None]


def test_relative_pose():
    a, b = GraphNode(torch.zeros(1, 1, 2, 2), grid(0, 0), pose(0.3, 5.0, -2.0)), \
        GraphNode(torch.zeros(1, 1, 2, 2), grid(0, 0), pose(-0.4, 1.0, 7.0))
    T_a_from_b = relative_pose(a, b)
    expected = np.linalg.inv(a.T_common_from_node[0].numpy()) @ b.T_common_from_node[0].numpy()
    assert np.allclose(T_a_from_b[0].numpy(), expected, atol=1e-12)


def test_a_senders_blob_lands_where_the_pose_puts_it():
    """The infrastructure 20 m ahead of the vehicle and turned by 90 degrees: a one-cell blob at the cell centre
    (5, 7) of its grid is at R (5, 7) + (20, 0) = (13, 5) in the vehicle frame - a vehicle cell centre, so the
    warped state (what the message CNN reads) has its whole peak there."""
    veh_grid, inf_grid = grid(-16, -16), grid(-16, -16)
    state_inf = torch.zeros(1, 1, *inf_grid.shape)
    state_inf[0, 0, int((7.0 + 16) // 2), int((5.0 + 16) // 2)] = 1.0  # row = y, col = x
    veh = GraphNode(torch.zeros(1, 1, *veh_grid.shape), veh_grid, torch.eye(4, dtype=torch.float64)[None])
    inf = GraphNode(state_inf, inf_grid, pose(math.pi / 2, 20.0, 0.0))
    warped, mask = warp_to_grid(inf.state, inf.grid, veh.grid, relative_pose(inf, veh))
    r, c = np.unravel_index(int(warped[0, 0].argmax()), veh_grid.shape)
    assert veh_grid.cell_centres()[r, c] == pytest.approx([13.0, 5.0], abs=1e-6)
    assert float(warped[0, 0, r, c]) == pytest.approx(1.0, abs=1e-4) and float(warped.sum()) == pytest.approx(1.0, abs=1e-4)
    assert float(mask.min()) == 0.0 and float(mask.max()) == 1.0  # only part of the vehicle grid is covered


def test_messages_outside_the_senders_range_do_not_count():
    """Masked mean: a cell the sender does not cover averages the receiver's own message only."""
    torch.manual_seed(0)
    mp = MessagePassing(4, rounds=1, aggregation=Aggregation.MEAN)
    veh_grid = grid(-16, -16)
    far = GraphNode(torch.rand(1, 4, 16, 16), grid(-16, -16), pose(0.0, 1000.0, 0.0))  # covers nothing
    ego = GraphNode(torch.rand(1, 4, 16, 16), veh_grid, torch.eye(4, dtype=torch.float64)[None])
    alone = mp([ego])[0]
    with_far = mp([ego, far])[0]
    assert torch.allclose(alone, with_far, atol=1e-6)
    near = GraphNode(torch.rand(1, 4, 16, 16), grid(-16, -16), pose(0.0, 0.0, 0.0))
    assert not torch.allclose(mp([ego, near])[0], alone)
    mx = MessagePassing(4, rounds=2, aggregation=Aggregation.MAX)
    out = mx([ego, near])
    assert len(out) == 2 and out[0].shape == (1, 4, 16, 16) and torch.isfinite(out[0]).all()


def test_convgru_gates():
    cell = ConvGRUCell(3, 2)
    x, h = torch.rand(1, 3, 5, 5), torch.rand(1, 2, 5, 5)
    with torch.no_grad():
        cell.gates.weight.zero_()
        cell.gates.bias.fill_(-30.0)  # z = 0: the state is kept
    assert torch.allclose(cell(x, h), h, atol=1e-6)
    with torch.no_grad():
        cell.gates.bias.fill_(30.0)  # z = 1, r = 1: the candidate replaces it
        cell.candidate.weight.zero_()
        cell.candidate.bias.fill_(0.5)
    assert torch.allclose(cell(x, h), torch.full_like(h, math.tanh(0.5)), atol=1e-6)
