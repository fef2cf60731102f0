"""World layout and traffic: path geometry, no red-light running, queues, no overlaps on a lane."""

from __future__ import annotations

import numpy as np
import pytest

from letvic.sim.actors import SignalCycle, simulate_traffic
from letvic.sim.config import SimConfig
from letvic.sim.ego import plan_ego
from letvic.sim.world import Path, build_intersection


@pytest.fixture(scope="module")
def scenes():
    cfg = SimConfig()
    out = []
    for seed in range(2):
        rng = np.random.default_rng(seed)
        world = build_intersection(rng, cfg.lanes_per_direction, cfg.infra_corner_offset_m, cfg.parked_per_curb,
                                   cfg.clutter_per_corner)
        ego = plan_ego(rng, world, cfg.ego_speed_mps, cfg.ego_start_m)
        traffic = simulate_traffic(rng, world, ego, 30.0, cfg.warmup_s, cfg.sim_dt_s, cfg.vehicle_rate_per_lane_hz,
                                   cfg.cyclist_share, (30, 30), cfg.signal_green_s)
        out.append((world, ego, traffic))
    return out


def test_path_pose_along_a_polyline():
    p = Path.from_vertices(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    assert p.length == pytest.approx(20.0)
    xy, yaw = p.pose(np.array([5.0, 15.0, 99.0]))
    assert np.allclose(xy, [[5, 0], [10, 5], [10, 10]])
    assert np.allclose(yaw, [0.0, np.pi / 2, np.pi / 2])


def test_signal_cycle_phases_are_exclusive():
    sig = SignalCycle((10.0, 15.0), 3.0)
    for t in np.arange(0, 60, 0.25):
        assert not (sig.is_green(t, 0) and sig.is_green(t, 1))
        assert sig.is_green(t, 0) == sig.is_green(t, 2)


def test_layout_has_occluders_and_turning_paths(scenes):
    world, _, _ = scenes[0]
    assert len(world.buildings.center) >= 1
    assert len(world.clutter.xy) >= 4
    turns = [p for p in world.paths if p.entry[0] != p.exit[0]]
    assert len(turns) == 8  # one left and one right turn per approach
    for p in world.paths:  # smooth: no vertex-to-vertex heading jump above 20 degrees
        d = np.diff(p.xy, axis=0)
        h = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        assert np.abs(np.diff(h)).max() < np.deg2rad(20)


def test_no_red_light_running_and_queues_form(scenes):
    crossings, stopped_at_red = 0, 0
    for world, _, traffic in scenes:
        for u in range(traffic.num_moving):
            path = traffic.paths[traffic.path_index[u]]
            if not np.isfinite(path.stop_s):
                continue
            front = traffic.s[:, u] + traffic.size[u, 0] / 2
            d = path.entry[0]
            for k in np.flatnonzero((front[:-1] < path.stop_s) & (front[1:] >= path.stop_s)):
                t = traffic.times[k + 1]
                crossings += 1
                # crossing is allowed while green, or within the 4 s yellow after green ended
                assert any(traffic.signal.is_green(t - x, d) for x in np.arange(0.0, 4.01, 0.05)), (u, t)
            v = np.diff(traffic.s[:, u]) / np.diff(traffic.times)
            waiting = (v < 0.1) & (front[1:] < path.stop_s) & (front[1:] > path.stop_s - 60)
            stopped_at_red += int(waiting.any())
    assert crossings > 10
    assert stopped_at_red > 3


def test_vehicles_on_a_path_never_overlap(scenes):
    for world, _, traffic in scenes:
        n_lane = len(world.paths)
        for pi in range(n_lane):
            members = np.flatnonzero(traffic.path_index == pi)
            for a in members:
                for b in members:
                    if a >= b:
                        continue
                    both = np.isfinite(traffic.s[:, a]) & np.isfinite(traffic.s[:, b])
                    gap = np.abs(traffic.s[both, a] - traffic.s[both, b]) - (traffic.size[a, 0] + traffic.size[b, 0]) / 2
                    assert (gap > -0.05).all(), (pi, a, b, gap.min())


def test_ego_is_present_and_moving(scenes):
    for world, ego, traffic in scenes:
        for t in (0.1, 5.0, 10.0):
            xy, yaw, vel = traffic.ego_pose(t)
            assert np.isfinite(xy).all()
        s = traffic.s[:, traffic.ego_uid]
        assert np.isfinite(s[traffic.times >= 0]).all()
        assert s[-1] > s[np.flatnonzero(traffic.times >= 0)[0]] + 10.0


def test_snapshot_velocity_matches_motion(scenes):
    _, _, traffic = scenes[0]
    a, b = traffic.snapshot(3.0), traffic.snapshot(3.1)
    common = np.intersect1d(a.uid, b.uid)
    ia = np.searchsorted(a.uid, common)
    ib = np.searchsorted(b.uid, common)
    est = (b.center[ib, :2] - a.center[ia, :2]) / 0.1
    mid = traffic.snapshot(3.05)
    im = np.searchsorted(mid.uid, common)
    assert np.median(np.linalg.norm(est - mid.velocity[im], axis=1)) < 0.2


def test_pedestrians_cross_only_on_red(scenes):
    checked = 0
    for _, _, traffic in scenes:
        for u in range(traffic.num_moving):
            path = traffic.paths[traffic.path_index[u]]
            if path.crosses < 0:
                continue
            s = traffic.s[:, u]
            on = np.isfinite(s) & (s > path.stop_s) & (s < path.exit_s)
            for k in np.flatnonzero(on):
                checked += 1
                assert not traffic.signal.is_green(traffic.times[k], path.crosses)
    assert checked > 0


def test_actors_rarely_overlap(scenes):
    from shapely.geometry import Polygon

    from letvic.geometry.boxes import Boxes3D

    overlaps, snapshots = 0, 0
    for _, _, traffic in scenes:
        for t in np.arange(0.5, 30.0, 1.5):
            snap = traffic.snapshot(float(t))
            corners = Boxes3D(snap.center, snap.size, snap.yaw, None, "site").corners_bev()
            polys = [Polygon(c) for c in corners]
            for i in range(len(polys)):
                near = np.flatnonzero(np.linalg.norm(snap.center[i + 1:, :2] - snap.center[i, :2], axis=1) < 15) + i + 1
                overlaps += sum(polys[i].intersection(polys[j]).area > 0.05 for j in near)
            snapshots += 1
    assert overlaps <= 0.1 * snapshots, (overlaps, snapshots)


def test_actors_enter_and_leave(scenes):
    for _, _, traffic in scenes:
        present = np.isfinite(traffic.s)
        first, last = present[0], present[-1]
        entered = (~first & present.any(axis=0)).sum()
        left = (present.any(axis=0) & ~last).sum()
        assert entered >= 3 and left >= 3


def test_ego_speed_is_in_the_configured_range(scenes):
    cfg = SimConfig()
    for _, ego, traffic in scenes:
        assert cfg.ego_speed_mps[0] <= ego.desired_speed <= cfg.ego_speed_mps[1]
        s = traffic.s[:, traffic.ego_uid]
        v = np.diff(s) / np.diff(traffic.times)
        v = v[np.isfinite(v)]
        assert v.max() <= cfg.ego_speed_mps[1] + 0.5
        assert v.min() >= 0.0
