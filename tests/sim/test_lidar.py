"""Ray casting: ground geometry, first hit wins, windowing equals brute force, cylinders, noise model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from letvic.sim.config import LidarConfig
from letvic.sim.lidar import GROUND_ID, NO_HIT, RayGrid, _hit_box, _hit_cylinder, cast

EXACT = dict(range_noise_m=0.0, dropout=0.0)


def _grid(**kw) -> RayGrid:
    cfg = dataclasses.replace(LidarConfig(beams=16, azimuth_res_deg=1.0), **{**EXACT, **kw})
    return RayGrid.build(cfg)


def _no_cyl():
    z = np.zeros(0)
    return np.zeros((0, 2)), z, z, z, z


def _cast(grid, centers, sizes, yaws, cyl=None, seed=0):
    centers = np.asarray(centers, dtype=float).reshape(-1, 3)
    sizes = np.asarray(sizes, dtype=float).reshape(-1, 3)
    cyl = cyl or _no_cyl()
    return cast(grid, centers, sizes, np.asarray(yaws, dtype=float).reshape(-1), np.full(len(centers), 0.5), *cyl,
                rng=np.random.default_rng(seed))


def test_ground_only_points_lie_on_the_ground_plane():
    grid = _grid(height_m=2.0)
    sweep = _cast(grid, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    assert len(sweep.points) > 0
    assert np.allclose(sweep.points[:, 2], -2.0, atol=1e-4)
    assert (sweep.hit_id == GROUND_ID).all()
    r = np.linalg.norm(sweep.points[:, :3], axis=1)
    assert r.max() <= grid.config.max_range_m
    # every downward ray whose ground hit is in range returns (no drop-out configured)
    dz = grid.dirs[..., 2]
    expected = np.count_nonzero((dz < 0) & (-2.0 / np.where(dz < 0, dz, -1) < grid.config.max_range_m))
    assert len(sweep.points) == expected
    assert ((sweep.points[:, 3] >= 0) & (sweep.points[:, 3] <= 255)).all()


def test_box_face_distance_and_first_hit_wins():
    grid = _grid(height_m=1.0)
    # a wall-like box 10 m ahead (front face at x = 9.5) and a second one behind it
    sweep = _cast(grid, [[10.0, 0.0, 0.0], [20.0, 0.0, 0.0]], [[1.0, 4.0, 2.0], [1.0, 4.0, 2.0]], [0.0, 0.0])
    on0 = sweep.points[sweep.hit_id == 0]
    assert len(on0) > 0
    assert np.allclose(on0[:, 0], 9.5, atol=1e-6)
    # the far box is fully hidden behind the near one (same angular size, farther)
    assert sweep.box_points[1] == 0
    assert sweep.box_unoccluded[1] > 0
    assert sweep.box_points[0] == sweep.box_unoccluded[0]


@pytest.mark.parametrize("fan", [False, True])
def test_windowed_cast_equals_brute_force(fan):
    kw = (dict(azimuth_fov_deg=100.0, pitch_deg=12.0, height_m=6.0, beams=24) if fan
          else dict(height_m=1.9, beam_layout="dense_horizon", beams=24))
    grid = _grid(**kw)
    rng = np.random.default_rng(3)
    n, m = 25, 12
    centers = np.column_stack([rng.uniform(-40, 40, n), rng.uniform(-40, 40, n), np.zeros(n)])
    cyl_xy = np.column_stack([rng.uniform(-30, 30, m), rng.uniform(-30, 30, m)])
    if fan:
        centers[:, 0] = np.abs(centers[:, 0]) + 3
        cyl_xy[:, 0] = np.abs(cyl_xy[:, 0]) + 3
    sizes = np.column_stack([rng.uniform(0.5, 12, n), rng.uniform(0.5, 3, n), rng.uniform(1, 4, n)])
    centers[:, 2] = -grid.height_m + sizes[:, 2] / 2
    yaws = rng.uniform(-np.pi, np.pi, n)
    radius = rng.uniform(0.1, 2.0, m)
    z0 = -grid.height_m + rng.uniform(0.0, 3.0, m)
    z1 = z0 + rng.uniform(1.0, 8.0, m)
    cyl = (cyl_xy, radius, z0, z1, np.full(m, 0.4))
    sweep = _cast(grid, centers, sizes, yaws, cyl=cyl)
    # brute force: every ray against every object
    d = grid.dirs
    dz = d[..., 2]
    depth = np.where(dz < 0, -grid.height_m / np.where(dz < 0, dz, -1), np.inf)
    ident = np.where(np.isfinite(depth), GROUND_ID, NO_HIT)
    with np.errstate(divide="ignore", invalid="ignore"):
        hits = [_hit_box(d, centers[i], sizes[i] / 2, yaws[i])[0] for i in range(n)]
        hits += [_hit_cylinder(d, cyl_xy[j], radius[j], z0[j], z1[j])[0] for j in range(m)]
    for k, t in enumerate(hits):
        closer = t < depth
        depth = np.where(closer, t, depth)
        ident = np.where(closer, k, ident)
    keep = depth < grid.config.max_range_m
    assert np.array_equal(np.sort(ident[keep]), np.sort(sweep.hit_id))
    counts = np.bincount(ident[keep][ident[keep] >= 0], minlength=n + m)
    assert np.array_equal(counts[:n], sweep.box_points)
    assert sweep.box_points.sum() > 50 and counts[n:].sum() > 20  # the scene is not trivially empty


@np.errstate(divide="ignore", invalid="ignore")
def test_cylinder_side_and_top():
    d = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [np.cos(0.3), np.sin(0.3), 0.0]])
    t, cos = _hit_cylinder(d, np.array([5.0, 0.0]), 0.5, -1.0, 1.0)
    assert t[0] == pytest.approx(4.5)
    assert cos[0] == pytest.approx(1.0)
    assert np.isinf(t[1])
    assert np.isinf(t[2])  # passes beside it
    t, cos = _hit_cylinder(d, np.array([0.0, 0.0]) + 0.1, 0.5, -3.0, -1.0)  # directly above the cylinder
    assert t[1] == pytest.approx(1.0)
    assert cos[1] == pytest.approx(1.0)
    # grazing incidence has a small cosine
    d = np.array([[np.cos(0.099), np.sin(0.099), 0.0]])
    t, cos = _hit_cylinder(d, np.array([5.0, 0.0]), 0.5, -1.0, 1.0)
    assert np.isfinite(t[0]) and cos[0] < 0.3


def test_dropout_and_range_noise():
    grid = _grid(height_m=2.0)
    base = _cast(grid, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    noisy_grid = RayGrid.build(dataclasses.replace(grid.config, dropout=0.3, range_noise_m=0.05))
    noisy = _cast(noisy_grid, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    assert 0.6 * len(base.points) < len(noisy.points) < 0.8 * len(base.points)
    assert np.std(noisy.points[:, 2] + 2.0) > 0.005


def test_beam_layouts():
    uniform = LidarConfig(beams=32).elevations_deg()
    dense = LidarConfig(beams=32, beam_layout="dense_horizon").elevations_deg()
    for el in (uniform, dense):
        assert len(el) == 32 and el[0] == pytest.approx(-25.0) and el[-1] == pytest.approx(15.0)
        assert np.all(np.diff(el) > 0)
    in_band = lambda el: sum(-7.0 <= e <= 2.0 for e in el)  # noqa: E731
    assert in_band(dense) >= 2 * in_band(uniform)
    from letvic.errors import ConfigError

    with pytest.raises(ConfigError, match="beam_layout"):
        LidarConfig(beam_layout="nope").validate("vehicle_lidar")


def test_fan_truncation_flag():
    grid = _grid(azimuth_fov_deg=60.0, height_m=3.0)
    sweep = _cast(grid, [[10.0, 0.0, -2.0], [10.0, 7.0, -2.0]], [[2.0, 2.0, 2.0], [2.0, 6.0, 2.0]], [0.0, 0.0])
    assert not sweep.box_truncated[0]
    assert sweep.box_truncated[1]  # reaches beyond the 30-degree half field


def test_ground_reflectivity_paints_markings():
    from letvic.sim.world import LANE_WIDTH_M, build_intersection

    world = build_intersection(np.random.default_rng(0), (2, 3), 3.0, (0, 1), (1, 2))
    wa, wb = world.half_width
    probe = np.array([
        [40.0, 0.05],  # centre line of road A
        [40.0, LANE_WIDTH_M / 2],  # middle of a lane
        [wb + 1.0, 0.25],  # a zebra stripe
        [wb + 1.0, 0.75],  # between stripes
        [40.0, wa + 1.0],  # sidewalk
    ])
    r = world.ground_reflectivity(probe)
    assert r[0] > 0.5 and r[2] > 0.5
    assert r[1] == pytest.approx(0.10) and r[3] == pytest.approx(0.10)
    assert r[4] == pytest.approx(0.25)
    grid = _grid(height_m=2.0)
    paint = _cast(grid, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    painted = cast(grid, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0), *_no_cyl(),
                   rng=np.random.default_rng(0), ground_reflectivity=lambda xy: np.full(len(xy), 0.65))
    assert painted.points[:, 3].mean() > 3 * paint.points[:, 3].mean()
