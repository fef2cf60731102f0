"""The fine map (decoder.fine_bev) and its infrastructure term (decoder.fine_bev_infrastructure)."""

import math
from dataclasses import replace

import pytest
import torch

from letvic.errors import ConfigError
from letvic.geometry.bev_grid import BEVGrid
from letvic.models.attention_vic import SideFeatures
from letvic.models.config import QueryInit, tiny
from letvic.models.fine_bev import FineBEV, fine_cell_centres
from letvic.models.letvic import LETVIC

BEV = BEVGrid.from_range((-8.0, -8.0, -5.0, 8.0, 8.0, 3.0), (4.0, 4.0))  # 4 x 4 BEV cells, a 8 x 8 fine map
INF = BEVGrid.from_range((0.0, -8.0, -5.0, 16.0, 8.0, 3.0), (1.0, 1.0))  # the roadside's own range, 16 x 16
C = 4


def _rotation_z(yaw: float, tx: float, ty: float) -> torch.Tensor:
    T = torch.eye(4)
    T[0, 0], T[0, 1], T[1, 0], T[1, 1] = math.cos(yaw), -math.sin(yaw), math.sin(yaw), math.cos(yaw)
    T[0, 3], T[1, 3] = tx, ty
    return T[None]


def _side(level: torch.Tensor, T_inf_from_veh: torch.Tensor, dt: float = 0.0, valid=None) -> SideFeatures:
    return SideFeatures([level], INF, T_inf_from_veh, torch.tensor([dt]), valid)


def _identity_term(m: FineBEV) -> FineBEV:
    with torch.no_grad():
        m.infrastructure["proj"].weight.copy_(torch.eye(C))
    return m


def test_cell_centres_are_row_major_at_mid_height():
    c = fine_cell_centres(BEV, (8, 8))
    assert c.shape == (64, 1, 3)
    torch.testing.assert_close(c[0, 0], torch.tensor([-7.0, -7.0, -1.0], dtype=torch.float64))
    torch.testing.assert_close(c[1, 0], torch.tensor([-5.0, -7.0, -1.0], dtype=torch.float64))  # next column = x
    torch.testing.assert_close(c[8, 0], torch.tensor([-7.0, -5.0, -1.0], dtype=torch.float64))  # next row = y


def test_the_term_starts_at_zero():
    torch.manual_seed(0)
    bev, level = torch.randn(1, 16, C), torch.randn(1, C, 8, 8)
    plain, with_inf = FineBEV(C, BEV), FineBEV(C, BEV, infrastructure=True)
    with_inf.proj.load_state_dict(plain.proj.state_dict())
    side = _side(torch.randn(1, C, 16, 16), _rotation_z(0.3, 2.0, 1.0), dt=0.2)
    torch.testing.assert_close(with_inf(bev, (4, 4), level, side), plain(bev, (4, 4), level), rtol=0, atol=0)


def test_the_roadside_level_lands_on_the_vehicle_cell_it_sees():
    # the roadside frame: the vehicle frame turned by 90 degrees and moved; a feature at roadside (x, y) =
    # (10.5, 2.5) is, in the vehicle frame, at R^T ((10.5, 2.5) - t)
    yaw, t = math.pi / 2, torch.tensor([9.0, 7.0])
    T_inf_from_veh = _rotation_z(yaw, float(t[0]), float(t[1]))
    level = torch.zeros(1, C, 16, 16)
    level[0, :, 10, 10] = torch.arange(1.0, C + 1)  # row 10 = y in [2, 3), col 10 = x in [10, 11)
    m = _identity_term(FineBEV(C, BEV, infrastructure=True))
    zeros = torch.zeros(1, 16, C), torch.zeros(1, C, 8, 8)
    out = m(zeros[0], (4, 4), zeros[1], _side(level, T_inf_from_veh))[0].reshape(8, 8, C)
    p_veh = torch.linalg.solve(T_inf_from_veh[0], torch.tensor([10.5, 2.5, -1.0, 1.0]))[:2]  # (-4.5, -1.5)
    col, row = int((p_veh[0] + 8) // 2), int((p_veh[1] + 8) // 2)
    assert (row, col) == (3, 1)
    peak = out.norm(dim=-1)
    assert peak.argmax().item() == row * 8 + col
    ratio = out[row, col] / torch.arange(1.0, C + 1)  # bilinear share of the one feature cell, the same per channel
    torch.testing.assert_close(ratio, ratio[:1].expand(C))
    # cells whose centre lies outside the roadside range read nothing (here: vehicle x > -1 maps to roadside y >= 8)
    centres = fine_cell_centres(BEV, (8, 8))[:, 0, :2].reshape(8, 8, 2)
    outside = centres[..., 0] > -1.0
    assert outside.any() and out[outside].abs().sum() == 0
    # no roadside frame for this sample: nothing either
    assert m(zeros[0], (4, 4), zeros[1], _side(level, T_inf_from_veh, valid=torch.tensor([False]))).abs().sum() == 0


def test_the_time_gain_scales_a_late_map():
    level = torch.ones(1, C, 16, 16)
    m = _identity_term(FineBEV(C, BEV, infrastructure=True))
    with torch.no_grad():
        m.infrastructure["time_gain"].weight.fill_(-2.0)  # 1 - 2 dt per channel
    zeros = torch.zeros(1, 16, C), torch.zeros(1, C, 8, 8)
    at0 = m(zeros[0], (4, 4), zeros[1], _side(level, _rotation_z(0.0, 8.0, 0.0), dt=0.0))
    late = m(zeros[0], (4, 4), zeros[1], _side(level, _rotation_z(0.0, 8.0, 0.0), dt=0.25))
    assert at0.abs().sum() > 0
    torch.testing.assert_close(late, 0.5 * at0)


def _fine_cfg(**decoder):
    base = tiny()
    return replace(base, encoder=replace(base.encoder, bev_shape=(16, 16)),
                   decoder=replace(base.decoder, query_init=QueryInit.BEV_HEATMAP, fine_bev=True, **decoder))


def test_model_builds_the_term_only_with_an_infrastructure_side():
    assert LETVIC(_fine_cfg(fine_bev_infrastructure=True)).fine_bev.infrastructure is not None
    assert LETVIC(_fine_cfg()).fine_bev.infrastructure is None
    assert LETVIC(_fine_cfg(fine_bev_infrastructure=True).vehicle_only()).fine_bev.infrastructure is None
    base = tiny()
    with pytest.raises(ConfigError, match="fine_bev_infrastructure needs decoder.fine_bev"):
        replace(base, decoder=replace(base.decoder, fine_bev_infrastructure=True))
