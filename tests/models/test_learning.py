"""The tiny preset overfits one hand-built 3-frame cooperative clip, then tracks it at inference."""

import time
from dataclasses import replace

import numpy as np
import pytest
import torch

from letvic.data.structures import AgentFrame, AgentRole, CooperativeFrame, ObjectLabels
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import invert, make_transform, rotation_z, transform_points
from letvic.models.config import small, tiny
from letvic.models.criterion import ClipMatcher
from letvic.models.letvic import LETVIC
from letvic.models.lifecycle import Lifecycle

DT = 0.1
ITERATIONS = 600
# world-frame objects: centre x, y, velocity vx, vy (cars 4.5 x 1.9 x 1.6 m, heading along the velocity)
OBJECTS = [(10.0, 5.0, 3.0, 0.0), (-15.0, -8.0, 0.0, 2.0), (22.0, -14.0, -2.0, 1.0), (-6.0, 16.0, 1.5, -0.6)]
SIZE = (4.5, 1.9, 1.6)
CZ = -1.0


def _surface_points(box: Boxes3D, n: int, rng) -> np.ndarray:
    """n points on the side faces and the top of each box (world frame)."""
    out = []
    for i in range(len(box)):
        l, w, h = box.size[i]
        u = rng.random((n, 3)) - 0.5
        face = rng.integers(0, 5, n)
        u[face == 0, 0], u[face == 1, 0] = 0.5, -0.5
        u[face == 2, 1], u[face == 3, 1] = 0.5, -0.5
        u[face == 4, 2] = 0.5
        local = u * np.array([l, w, h])
        c, s = np.cos(box.yaw[i]), np.sin(box.yaw[i])
        xy = local[:, :2] @ np.array([[c, s], [-s, c]])
        out.append(np.concatenate([xy + box.center[i, :2], local[:, 2:] + box.center[i, 2]], 1))
    return np.concatenate(out)


def build_clip(seed: int = 0) -> list[CooperativeFrame]:
    rng = np.random.default_rng(seed)
    T_world_from_inf = make_transform(rotation_z(np.pi), [35.0, 5.0, 0.0])
    frames = []
    for k in range(3):
        t = k * DT
        T_world_from_veh = make_transform(rotation_z(0.02 * k), [2.0 * t, 0.0, 0.0])
        obj = np.array(OBJECTS)
        centre = np.c_[obj[:, :2] + obj[:, 2:] * t, np.full(len(obj), CZ)]
        world = Boxes3D(centre, np.tile(SIZE, (len(obj), 1)), np.arctan2(obj[:, 3], obj[:, 2]), obj[:, 2:], "world")
        pts = _surface_points(world, 250, rng)
        ground = np.c_[rng.uniform(-50, 50, (600, 2)), np.full(600, -1.8)]
        pts = np.concatenate([pts, ground])
        pts = np.c_[pts, rng.uniform(0, 255, len(pts))].astype(np.float32)
        veh_pts = transform_points(invert(T_world_from_veh), pts)
        inf_pts = transform_points(invert(T_world_from_inf), pts)
        inf_pts = inf_pts[inf_pts[:, 0] > 0]
        veh = AgentFrame(AgentRole.VEHICLE, f"{k:06d}", "0001", t, veh_pts, T_world_from_veh)
        inf = AgentFrame(AgentRole.INFRASTRUCTURE, f"{k:06d}", "0001", t, inf_pts, T_world_from_inf)
        T_veh_from_inf = invert(T_world_from_veh) @ T_world_from_inf
        gt = ObjectLabels(world.transform(invert(T_world_from_veh), "vehicle_lidar"),
                          class_name=["car"] * len(obj), track_id=[str(i + 1) for i in range(len(obj))])
        frames.append(CooperativeFrame(veh, inf, T_veh_from_inf, 0.0, gt))
    return frames


def run_clip(model, frames, assigner):
    state = model.initial_state()
    outs = []
    for f in frames:
        out = model.step(f, state, assigner)
        state = out.state
        outs.append(out)
    return outs


def _recall_and_ids(model, frames):
    model.eval()
    with torch.no_grad():
        outs = run_clip(model, frames, Lifecycle(model.cfg.tracking))
    hits, total, ids_per_obj = 0, 0, {}
    for f, out in zip(frames, outs):
        rep = out.tracked_objects(model.cfg.classes)
        for g in range(len(f.gt)):
            total += 1
            if len(rep.boxes) == 0:
                continue
            d = np.linalg.norm(rep.boxes.center[:, :2] - f.gt.boxes.center[g, :2], axis=1)
            j = int(d.argmin())
            if d[j] <= 1.0:
                hits += 1
                ids_per_obj.setdefault(f.gt.track_id[g], []).append(int(rep.track_ids[j]))
    return hits / total, ids_per_obj


def _fit(model, frames, iterations: int, lr: float, one_cycle: bool = False) -> list[float]:
    """AdamW (+ optional one-cycle schedule) on one clip, gradient clipping at 35; the clip losses."""
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=0.0)
    sched = (torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=iterations, pct_start=0.1)
             if one_cycle else None)
    matcher = ClipMatcher(model.cfg.loss, model.cfg.num_classes, model.cfg.encoder)
    losses = []
    for it in range(iterations):
        model.train()
        matcher.start_clip()
        run_clip(model, frames, matcher)
        loss = matcher.clip_loss().total
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 35.0)
        opt.step()
        if sched is not None:
            sched.step()
        losses.append(float(loss.detach()))
        if it % 50 == 0:
            print(it, f"{losses[-1]:.3f}", flush=True)
    return losses


@pytest.mark.slow
def test_tiny_overfits_a_clip_and_tracks_it():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # many tiny ops: one thread is several times faster on a shared 2-core machine
    try:
        _overfit_and_track()
    finally:
        torch.set_num_threads(threads)


def _overfit_and_track():
    torch.manual_seed(0)
    frames = build_clip()
    # the QIM's random track drop is off: on a single 3-frame clip it would teach the detect queries to
    # re-detect tracked objects (duplicates at inference), which many clips otherwise average out
    cfg = tiny()
    model = LETVIC(replace(cfg, tracking=replace(cfg.tracking, train_drop_prob=0.0)))
    t0 = time.perf_counter()
    losses = _fit(model, frames, ITERATIONS, lr=2e-3, one_cycle=True)
    first, last = np.mean(losses[:5]), np.mean(losses[-5:])
    print(f"loss {first:.3f} -> {last:.3f} ({first / last:.1f}x) in {time.perf_counter() - t0:.0f} s")
    assert first / last >= 5.0
    recall, ids = _recall_and_ids(model, frames)
    print(f"recall within 1 m {recall:.2f}; ids {ids}")
    assert recall >= 0.8
    for obj, seen in ids.items():
        assert len(set(seen)) == 1, f"object {obj} changed track id: {seen}"


def test_tiny_loss_falls_within_a_few_steps():
    """Fast guard of the training path (the slow test above is the real overfit check)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        torch.manual_seed(0)
        frames = build_clip()
        model = LETVIC(tiny())
        opt = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=0.0)
        matcher = ClipMatcher(model.cfg.loss, model.cfg.num_classes)
        losses = []
        for _ in range(12):
            matcher.start_clip()
            run_clip(model, frames, matcher)
            loss = matcher.clip_loss().total
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
    finally:
        torch.set_num_threads(threads)
    assert np.isfinite(losses).all()
    assert np.mean(losses[-3:]) < 0.8 * np.mean(losses[:3]), losses


@pytest.mark.slow
def test_small_learns_a_frame_within_a_few_dozen_steps():
    """The CPU preset must converge fast (docs/model.md "Trainability": before the BatchNorm and
    box-head fixes it did not overfit one clip in 200 steps, and scored nothing in eval mode)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        torch.manual_seed(0)
        frames = build_clip()[:1]
        cfg = small()
        model = LETVIC(replace(cfg, tracking=replace(cfg.tracking, train_drop_prob=0.0, train_fp_ratio=0.0)))
        losses = _fit(model, frames, 60, lr=1e-3)
        model.eval()
        with torch.no_grad():
            inputs = model.prepare(frames[0], model.initial_state())
            sides = model.side_features(inputs)
            bev = model.encode_bev(inputs, model.initial_state(), sides)
            heat_map, heat_shape = model.decoder_map(bev, sides)  # the fine map in `small`
            init = model.heatmap_queries(heat_map, heat_shape)
    finally:
        torch.set_num_threads(threads)
    first, last = np.mean(losses[:3]), np.mean(losses[-3:])
    assert first / last >= 4.0, losses
    # at inference (BatchNorm on running statistics) the G strongest heatmap peaks are the G cars' cells
    from letvic.models.heatmap import heatmap_targets

    target = heatmap_targets(inputs.gt.boxes, inputs.gt.labels, model.cfg.encoder.grid, heat_shape,
                             model.cfg.num_classes)
    gt_cells = set((target.max(-1).values == 1.0).nonzero().flatten().tolist())
    assert set(init.cells[: len(gt_cells)].tolist()) == gt_cells
