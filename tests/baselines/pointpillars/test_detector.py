"""The PointPillars detector on the bundled fixture: every fusion mode's forward, loss, backward and detect."""

from pathlib import Path

import numpy as np
import pytest
import torch

from letvic.baselines.pointpillars import FusionMode, PointPillars, preset
from letvic.data.spd_reader import SPDDataset
from letvic.data.structures import AgentRole

FIXTURE = Path(__file__).resolve().parents[2] / "fixtures" / "spd_mini"


@pytest.fixture(scope="module")
def frames():
    ds = SPDDataset(FIXTURE)
    with_inf, without = ds[0], ds[5]
    assert with_inf.infrastructure is not None and without.infrastructure is None
    return with_inf, without


def _grads(module):
    return [p.grad for p in module.parameters() if p.grad is not None and p.grad.abs().sum() > 0]


@pytest.mark.parametrize("fusion", list(FusionMode))
def test_forward_loss_backward_detect(fusion, frames):
    torch.manual_seed(0)
    model = PointPillars(preset("tiny", fusion))
    model.train()
    frame, vehicle_only = frames
    loss = model.loss(frame)
    assert torch.isfinite(loss.total) and loss.num_positive >= loss.num_gt > 0
    loss.total.backward()
    assert _grads(model.vehicle_pillars) and _grads(model.trunk) and _grads(model.head)
    if fusion in (FusionMode.INTERMEDIATE, FusionMode.LATE):
        assert _grads(model.infrastructure_pillars), "infrastructure encoder must learn"
    else:
        assert model.infrastructure_pillars is None
    # a frame without an infrastructure sweep runs vehicle-only in every mode
    assert torch.isfinite(model.loss(vehicle_only).total)
    model.eval()
    for f in frames:
        dets = model.detect(f)
        assert dets.boxes.frame == "vehicle_lidar" and len(dets) <= model.cfg.max_boxes
        assert set(dets.class_names.tolist()) <= set(model.classes)


def test_late_fusion_trains_the_infrastructure_side_on_its_own_labels(frames):
    frame, _ = frames
    model = PointPillars(preset("tiny", FusionMode.LATE))
    sides = model(model.prepare(frame))
    assert [s.role for s in sides] == [AgentRole.VEHICLE, AgentRole.INFRASTRUCTURE]
    assert sides[1].anchors.grid == model.infrastructure_grid
    n = model.cfg.anchors.per_location * model.infrastructure_grid.height * model.infrastructure_grid.width
    assert sides[1].head.cls_logits.shape == (1, n) and sides[1].head.box_deltas.shape == (1, n, 7)
    veh_only = PointPillars(preset("tiny", FusionMode.VEHICLE))
    inf_labels = frame.infrastructure.labels
    c, g = inf_labels.boxes.center, model.infrastructure_pillars.grid
    in_range = int(((c[:, 0] >= g.x_min) & (c[:, 0] < g.x_max) & (c[:, 1] >= g.y_min) & (c[:, 1] < g.y_max)).sum())
    assert in_range > 0
    assert model.loss(frame).num_gt == veh_only.loss(frame).num_gt + in_range


def test_early_fusion_moves_infrastructure_points_into_the_vehicle_frame(frames, monkeypatch):
    frame, _ = frames
    model = PointPillars(preset("tiny", FusionMode.EARLY))
    seen = []
    original = model.vehicle_pillars.forward
    monkeypatch.setattr(model.vehicle_pillars, "forward", lambda pts, g=None: seen.append(pts[0]) or original(pts, g))
    model.eval()
    model.detect(frame)
    points = seen[0].double().numpy()
    n_veh = frame.vehicle.points.shape[0]
    assert points.shape[0] == n_veh + frame.infrastructure.points.shape[0]
    inf = frame.infrastructure.points[:, :3].astype(np.float64)
    expected = inf @ frame.T_veh_from_inf[:3, :3].T + frame.T_veh_from_inf[:3, 3]
    np.testing.assert_allclose(points[n_veh:, :3], expected, atol=1e-3)


def test_checkpointed_state_excludes_anchors(frames):
    model = PointPillars(preset("tiny", FusionMode.LATE))
    keys = model.state_dict().keys()
    assert not any("anchor" in k for k in keys)
    assert any(k.startswith("infrastructure_pillars.") for k in keys)


def test_late_fusion_moves_infrastructure_boxes_into_the_vehicle_frame_and_merges(frames, monkeypatch):
    from letvic.data.objects import Detections
    from letvic.geometry.boxes import Boxes3D

    frame, _ = frames
    model = PointPillars(preset("tiny", FusionMode.LATE)).eval()
    T = frame.T_veh_from_inf
    seen_by_both = np.array([12.0, 3.0, -1.0])  # vehicle frame
    only_inf = np.array([30.0, -8.0, -1.0])
    to_inf = np.linalg.inv(T)
    inf_centres = (np.c_[np.stack([seen_by_both + [0.5, 0, 0], only_inf]), np.ones(2)] @ to_inf.T)[:, :3]

    def fake(side):
        if side.role is AgentRole.VEHICLE:
            return Detections(Boxes3D([seen_by_both], [[4.5, 1.9, 1.6]], [0.2]), ["car"], [0.5])
        yaw = 0.2 - np.arctan2(T[1, 0], T[0, 0])
        return Detections(Boxes3D(inf_centres, [[4.5, 1.9, 1.6]] * 2, [yaw, yaw], frame="infrastructure_lidar"),
                          ["car", "car"], [0.5, 0.8])

    monkeypatch.setattr(model, "decode_side", fake)
    dets = model.detect(frame)
    assert dets.boxes.frame == "vehicle_lidar" and len(dets) == 2
    np.testing.assert_allclose(dets.boxes.center[0], only_inf, atol=1e-9)  # best score first
    np.testing.assert_allclose(dets.boxes.center[1], seen_by_both + [0.25, 0, 0], atol=1e-9)  # equal weights
    np.testing.assert_allclose(dets.boxes.yaw, [0.2, 0.2], atol=1e-9)
