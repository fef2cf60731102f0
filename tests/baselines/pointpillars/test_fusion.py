"""Intermediate fusion: the BEV warp puts infrastructure features at the right vehicle cells; fusion modules."""

import math

import numpy as np
import torch

from letvic.baselines.pointpillars.config import BEVFusionKind
from letvic.baselines.pointpillars.fusion import ConcatFusion, MaxFusion, build_fusion, warp_to_grid
from letvic.geometry import BEVGrid, invert, make_transform, rotation_z

INF = BEVGrid(0.0, -8.0, -5.0, 16.0, 8.0, 3.0, 1.0, 1.0)  # 16 x 16 cells of 1 m
VEH = BEVGrid(-8.0, -8.0, -5.0, 8.0, 8.0, 3.0, 1.0, 1.0)


def test_blob_lands_at_the_calibrated_vehicle_cell():
    T_veh_from_inf = make_transform(rotation_z(math.pi / 2), [-6.0, -4.0, 1.5])
    feats = torch.zeros(1, 2, 16, 16)
    feats[0, :, 5, 10] = torch.tensor([1.0, 3.0])  # infrastructure cell centre x = 10.5, y = -2.5
    p_veh = T_veh_from_inf @ np.array([10.5, -2.5, 0.0, 1.0])  # -> (-3.5, 6.5): vehicle row 14, col 4
    row, col, inside = VEH.cell_index(p_veh[None, :2])
    assert inside[0] and (row[0], col[0]) == (14, 4)
    T_inf_from_veh = torch.as_tensor(invert(T_veh_from_inf), dtype=torch.float32)[None]
    warped, coverage = warp_to_grid(feats, INF, VEH, T_inf_from_veh)
    assert warped.shape == (1, 2, 16, 16)
    torch.testing.assert_close(warped[0, :, 14, 4], torch.tensor([1.0, 3.0]))
    assert float(warped.abs().sum()) == 4.0  # nowhere else
    # coverage: vehicle cells whose centre maps into the infrastructure range
    xy = VEH.cell_centres().reshape(-1, 2)
    src = (invert(T_veh_from_inf)[:2, :2] @ xy.T).T + invert(T_veh_from_inf)[:2, 3]
    expected = ((src[:, 0] >= 0) & (src[:, 0] <= 16) & (np.abs(src[:, 1]) <= 8)).reshape(16, 16)
    assert (coverage[0, 0].numpy() > 0).tolist() == expected.tolist()


def test_identity_warp_between_equal_grids_is_exact():
    feats = torch.randn(1, 3, 16, 16)
    warped, coverage = warp_to_grid(feats, VEH, VEH, torch.eye(4)[None])
    torch.testing.assert_close(warped, feats)
    assert bool((coverage == 1).all())


def test_concat_fusion_starts_as_the_vehicle_features_and_learns():
    fusion = build_fusion(BEVFusionKind.CONCAT, 4)
    assert isinstance(fusion, ConcatFusion)
    veh, inf = torch.randn(1, 4, 5, 5), torch.randn(1, 4, 5, 5)
    cov = torch.ones(1, 1, 5, 5)
    torch.testing.assert_close(fusion(veh, inf, cov), veh, atol=0.2, rtol=0)  # close to the vehicle features
    torch.testing.assert_close(fusion(veh, None, None), veh)  # no infrastructure: the same path with zeros
    fusion(veh, inf, cov).sum().backward()
    assert fusion.conv.weight.grad[:, 4:8].abs().sum() > 0  # the infrastructure channels get gradients


def test_max_fusion_only_where_covered():
    fusion = build_fusion(BEVFusionKind.MAX, 1)
    assert isinstance(fusion, MaxFusion)
    veh = torch.zeros(1, 1, 1, 2)
    inf = torch.ones(1, 1, 1, 2)
    cov = torch.tensor([[[[1.0, 0.0]]]])
    assert fusion(veh, inf, cov).flatten().tolist() == [1.0, 0.0]
