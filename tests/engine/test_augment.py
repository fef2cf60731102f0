import numpy as np
import pytest

from letvic.data.structures import AgentFrame, AgentRole, Clip, CooperativeFrame, ObjectLabels
from letvic.engine.augment import AugmentConfig, augment_clip, sample_transform
from letvic.geometry import Boxes3D, compose, invert, make_transform, rotation_z, transform_points


def _frame(t: float, ego_x: float) -> CooperativeFrame:
    rng = np.random.default_rng(0)
    gt = ObjectLabels(Boxes3D([[12.0, 4.0, 0.0]], [[4.5, 1.9, 1.6]], [0.6], [[3.0, 1.0]]),
                      class_name=["car"], track_id=["000001"])
    local = rng.uniform(-0.45, 0.45, size=(200, 3)) * gt.boxes.size[0]
    c, s = np.cos(0.6), np.sin(0.6)
    pts_veh = np.c_[local[:, 0] * c - local[:, 1] * s + 12.0, local[:, 0] * s + local[:, 1] * c + 4.0, local[:, 2],
                    np.full(200, 50.0)]
    T_veh_from_inf = make_transform(rotation_z(2.1), [30.0, -10.0, 4.0])
    pts_inf = transform_points(invert(T_veh_from_inf), pts_veh)
    T_world_from_ego = make_transform(rotation_z(0.3), [ego_x, 5.0, 0.0])
    veh = AgentFrame(AgentRole.VEHICLE, "000001", "0001", t, pts_veh, T_world_from_ego,
                     make_transform(np.eye(3), [0.0, 0.0, 1.9]), gt)
    inf = AgentFrame(AgentRole.INFRASTRUCTURE, "000101", "0101", t - 0.05, pts_inf,
                     compose(T_world_from_ego, veh.T_ego_from_lidar, T_veh_from_inf))
    return CooperativeFrame(veh, inf, T_veh_from_inf, 0.05, gt)


@pytest.mark.parametrize("seed", range(8))
def test_infrastructure_still_lines_up(seed):
    clip = Clip("0001", [_frame(0.0, 100.0), _frame(0.1, 101.0)])
    cfg = AugmentConfig(rotation_deg=45.0, flip_prob=0.5, scale_range=(0.9, 1.1))
    out = augment_clip(clip, cfg, np.random.default_rng(seed))
    for before, after in zip(clip.frames, out.frames):
        inf_in_veh = transform_points(after.T_veh_from_inf, after.infrastructure.points)
        inside = after.gt.boxes.contains_points(inf_in_veh)[0]
        assert inside.mean() > 0.99
        assert after.gt.boxes.contains_points(after.vehicle.points)[0].mean() > 0.99
        # world geometry is unchanged: a vehicle point maps to the same world point
        np.testing.assert_allclose(
            transform_points(after.vehicle.T_world_from_lidar, after.vehicle.points)[:, :3],
            transform_points(before.vehicle.T_world_from_lidar, before.vehicle.points)[:, :3], atol=1e-3)
        np.testing.assert_array_equal(after.infrastructure.points, before.infrastructure.points)
    # ego motion between the two frames is expressed consistently in the augmented frame
    p0, p1 = out.frames[0].vehicle.T_world_from_lidar, out.frames[1].vehicle.T_world_from_lidar
    q0, q1 = clip.frames[0].vehicle.T_world_from_lidar, clip.frames[1].vehicle.T_world_from_lidar
    A = invert(p0) @ q0
    np.testing.assert_allclose(invert(p0) @ p1, A @ (invert(q0) @ q1) @ invert(A), atol=1e-9)


def test_flip_mirrors_yaw_and_velocity():
    clip = Clip("0001", [_frame(0.0, 0.0)])
    cfg = AugmentConfig(rotation_deg=0.0, flip_prob=1.0, scale_range=(1.0, 1.0))
    out = augment_clip(clip, cfg, np.random.default_rng(0)).frames[0]
    assert out.gt.boxes.yaw[0] == pytest.approx(-0.6)
    np.testing.assert_allclose(out.gt.boxes.velocity[0], [3.0, -1.0])
    np.testing.assert_allclose(out.gt.boxes.center[0], [12.0, -4.0, 0.0])


def test_off_is_identity():
    A = sample_transform(AugmentConfig.off(), np.random.default_rng(3))
    np.testing.assert_allclose(A, np.eye(4))
