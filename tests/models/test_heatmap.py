"""BEV centre heatmap: targets, loss, query selection, and the anchor-like matching it enables."""

import math
from dataclasses import replace

import pytest
import torch

from letvic.geometry.bev_grid import BEVGrid
from letvic.models.config import LossConfig, QueryInit, tiny
from letvic.models.criterion import ClipMatcher
from letvic.models.heatmap import BEVHeatmapQueries, gaussian_focal_loss, gaussian_radius, heatmap_targets
from letvic.models.inputs import GroundTruth
from letvic.models.letvic import LETVIC
from letvic.models.track_state import QueryCandidates

GRID = BEVGrid.from_range((-10.0, -20.0, -5.0, 10.0, 20.0, 3.0), (2.0, 2.0))  # 20 rows (y) x 10 cols (x)
SHAPE = (20, 10)


def _box(x, y, l=4.0, w=2.0):
    return torch.tensor([[x, y, -1.0, l, w, 1.5, 0.0, 0.0, 0.0]])


def test_target_peak_is_one_at_the_cell_of_the_centre_rows_are_y():
    t = heatmap_targets(_box(3.1, -13.0), torch.tensor([1]), GRID, SHAPE, 3)
    assert t.shape == (200, 3)
    # x = 3.1 -> col floor((3.1 + 10) / 2) = 6; y = -13 -> row floor((-13 + 20) / 2) = 3
    assert t[3 * 10 + 6, 1] == 1.0 and (t == 1.0).sum() == 1
    assert t[:, 0].abs().sum() == 0 and t[:, 2].abs().sum() == 0
    assert 0 < t[3 * 10 + 7, 1] < 1 and t[3 * 10 + 7, 1] > t[3 * 10 + 8, 1]


def test_target_two_objects_same_class_take_the_max_and_outside_is_ignored():
    boxes = torch.cat([_box(-9.0, -19.0), _box(9.0, 19.0), _box(30.0, 0.0)])
    t = heatmap_targets(boxes, torch.tensor([0, 0, 0]), GRID, SHAPE, 1)
    assert t[0, 0] == 1.0 and t[199, 0] == 1.0 and (t == 1.0).sum() == 2
    empty = heatmap_targets(torch.zeros(0, 9), torch.zeros(0, dtype=torch.long), GRID, SHAPE, 1)
    assert empty.abs().sum() == 0


def test_gaussian_radius_known_value_and_monotonic():
    # CenterNet's rule for a 4 x 2 cell box at overlap 0.1: cases 4.57, 8.68 and 1.2 (by hand) -> 1.2
    r = gaussian_radius(torch.tensor([4.0, 8.0]), torch.tensor([2.0, 4.0]), 0.1)
    assert math.isclose(float(r[0]), 1.2, rel_tol=1e-4) and r[1] > r[0]


def test_gaussian_focal_loss_prefers_the_target():
    t = heatmap_targets(_box(0.0, 0.0), torch.tensor([0]), GRID, SHAPE, 1)
    good = torch.where(t == 1.0, torch.tensor(4.0), torch.tensor(-6.0))
    bad = torch.where(t == 1.0, torch.tensor(-6.0), torch.tensor(4.0))
    assert gaussian_focal_loss(good, t) < 0.1 < gaussian_focal_loss(bad, t)


def test_queries_start_at_the_strongest_local_maxima():
    torch.manual_seed(0)
    q = BEVHeatmapQueries(embed_dims=8, num_classes=2, num_queries=5)
    bev = torch.zeros(1, 200, 8)
    with torch.no_grad():  # a head that reads channel 0 as the class-1 logit
        q.head[0].weight.zero_(), q.head[0].bias.zero_(), q.head[2].weight.zero_()
        q.head[0].weight[0, 0] = 1.0
        q.head[2].weight[1, 0] = 1.0
        q.head[2].bias.fill_(-5.0)
    bev[0, 3 * 10 + 6, 0] = 9.0  # strong peak
    bev[0, 3 * 10 + 7, 0] = 8.0  # its neighbour: not a local maximum
    bev[0, 15 * 10 + 2, 0] = 7.0  # second peak
    out = q(bev, SHAPE)
    assert out.cells[:2].tolist() == [36, 152]
    assert 37 not in out.cells[:4].tolist()
    # reference = cell centre, normalised: col 6 of 10 -> 0.65, row 3 of 20 -> 0.175; z mid-height
    torch.testing.assert_close(out.reference[0, 0], torch.tensor([0.65, 0.175, 0.5]))
    assert out.content.shape == (1, 5, 8) and out.pos.shape == (1, 5, 8) and out.logits.shape == (200, 2)


def test_matcher_assigns_the_query_born_at_the_object():
    """With anchors, the centre cost uses the birth cell, not a prediction that drifted elsewhere."""
    gt = GroundTruth(_box(5.0, 5.0), torch.tensor([0]), ("a",))
    codes = torch.zeros(1, 2, 10)
    codes[0, 0, :2] = torch.tensor([5.0, 5.0])  # query 0 predicts the object's place ...
    codes[0, 1, :2] = torch.tensor([-8.0, -8.0])  # ... query 1 predicts far away
    cand = QueryCandidates(is_track=torch.zeros(2, dtype=torch.bool), ids=torch.full((2,), -1),
                           miss_counts=torch.zeros(2, dtype=torch.long), class_logits=torch.zeros(1, 2, 1),
                           box_codes=codes, scores=torch.zeros(2), labels=torch.zeros(2, dtype=torch.long),
                           boxes=torch.zeros(2, 9), next_id=0)
    m = ClipMatcher(LossConfig(), 1)
    assert m.match(cand, gt).tolist() == [0, -1]
    # ... but query 1 was born at the object's cell: it gets the object
    anchored = replace(cand, anchor_xy=torch.tensor([[-8.0, -8.0], [5.0, 5.0]]))
    assert m.match(anchored, gt).tolist() == [-1, 0]


def _frame():
    import numpy as np

    from letvic.data.structures import AgentFrame, AgentRole, CooperativeFrame, ObjectLabels
    from letvic.geometry.boxes import Boxes3D

    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-40, 40, (3000, 2)), rng.uniform(-1.8, 0.0, 3000), rng.uniform(0, 1, 3000)]
    veh = AgentFrame(AgentRole.VEHICLE, "000000", "0001", 0.0, pts.astype(np.float32), np.eye(4))
    gt = ObjectLabels(Boxes3D([[10.0, 5.0, -1.0]], [[4.5, 1.9, 1.6]], [0.0], frame="vehicle_lidar"),
                      class_name=["car"], track_id=["1"])
    return CooperativeFrame(veh, None, None, 0.0, gt)


def test_heatmap_loss_enters_the_clip_loss_and_reaches_the_head():
    cfg = tiny()
    cfg = replace(cfg, decoder=replace(cfg.decoder, query_init=QueryInit.BEV_HEATMAP))
    torch.manual_seed(0)
    model = LETVIC(cfg)
    assert model.query_embedding is None and model.heatmap_queries is not None
    matcher = ClipMatcher(cfg.loss, cfg.num_classes, cfg.encoder)
    matcher.start_clip()
    model.step(_frame(), model.initial_state(), matcher)
    loss = matcher.clip_loss()
    assert loss.heatmap > 0 and math.isclose(float(loss.total.detach()), float((loss.cls.sum() + loss.box.sum()).detach()) + loss.heatmap,
                                             rel_tol=1e-5)
    loss.total.backward()
    assert model.heatmap_queries.head[-1].weight.grad.abs().sum() > 0
    # without the encoder configuration the matcher cannot build targets: a clear error
    bare = ClipMatcher(cfg.loss, cfg.num_classes)
    bare.start_clip()
    try:
        model.step(_frame(), model.initial_state(), bare)
    except ValueError as exc:
        assert "encoder=model.cfg.encoder" in str(exc)
    else:
        raise AssertionError("expected a ValueError")


def test_offset_targets_are_centre_minus_cell_centre_in_cells():
    from letvic.models.heatmap import offset_loss, offset_targets

    # x = 3.1 -> 6.55 cells: col 6, offset 0.05; y = -13.9 -> 3.05 cells: row 3, offset -0.45; outside ignored
    cells, off = offset_targets(torch.cat([_box(3.1, -13.9), _box(30.0, 0.0)]), GRID, SHAPE)
    assert cells.tolist() == [36]
    torch.testing.assert_close(off, torch.tensor([[0.05, -0.45]]), atol=1e-5, rtol=0)
    pred = torch.zeros(200, 2)
    pred[36] = torch.tensor([0.05, -0.45])
    assert float(offset_loss(pred, _box(3.1, -13.9), GRID, SHAPE)) < 1e-5
    assert math.isclose(float(offset_loss(torch.zeros(200, 2), _box(3.1, -13.9), GRID, SHAPE)), 0.5, rel_tol=1e-4)


def test_offset_head_moves_the_query_reference_off_the_cell_centre():
    q = BEVHeatmapQueries(embed_dims=8, num_classes=1, num_queries=3, offset=True)
    bev = torch.zeros(1, 200, 8)
    bev[0, 36, 0] = 9.0
    with torch.no_grad():
        q.head[0].weight.zero_(), q.head[0].bias.zero_(), q.head[2].weight.zero_()
        q.head[0].weight[0, 0] = 1.0
        q.head[2].weight[0, 0] = 1.0
        start = q(bev, SHAPE)
        torch.testing.assert_close(start.reference[0, 0], torch.tensor([0.65, 0.175, 0.5]))  # zero-init head
        q.offset_head[-1].bias.copy_(torch.tensor([0.25, -0.5]))
        moved = q(bev, SHAPE)
    # col 6 + 0.5 + 0.25 = 6.75 of 10 cols; row 3 + 0.5 - 0.5 = 3 of 20 rows
    torch.testing.assert_close(moved.reference[0, 0], torch.tensor([0.675, 0.15, 0.5]))
    assert moved.offsets.shape == (200, 2) and moved.query_probabilities().shape == (3, 1)


def test_offset_loss_enters_the_clip_loss_and_trains_the_offset_head():
    cfg = tiny()
    cfg = replace(cfg, decoder=replace(cfg.decoder, query_init=QueryInit.BEV_HEATMAP, heatmap_offset=True))
    torch.manual_seed(0)
    model = LETVIC(cfg)
    matcher = ClipMatcher(cfg.loss, cfg.num_classes, cfg.encoder)
    matcher.start_clip()
    model.step(_frame(), model.initial_state(), matcher)
    loss = matcher.clip_loss()
    assert loss.offset > 0
    parts = float((loss.cls.sum() + loss.box.sum()).detach()) + loss.heatmap + loss.offset
    assert math.isclose(float(loss.total.detach()), parts, rel_tol=1e-5)
    loss.total.backward()
    assert model.heatmap_queries.offset_head[-1].weight.grad.abs().sum() > 0


def test_heatmap_score_multiplies_detect_query_scores_only_at_inference():
    from letvic.models.lifecycle import Lifecycle

    base = tiny()
    torch.manual_seed(0)
    plain_cfg = replace(base, decoder=replace(base.decoder, query_init=QueryInit.BEV_HEATMAP))
    plain = LETVIC(plain_cfg).eval()
    scored = LETVIC(replace(plain_cfg, decoder=replace(plain_cfg.decoder, heatmap_score=True))).eval()
    scored.load_state_dict(plain.state_dict())
    with torch.no_grad():
        a = plain.step(_frame(), plain.initial_state(), Lifecycle(base.tracking))
        b = scored.step(_frame(), scored.initial_state(), Lifecycle(base.tracking))
    assert torch.all(b.scores <= a.scores + 1e-7) and torch.any(b.scores < a.scores - 1e-4)
    # the classification logits (what the loss sees) are the same
    torch.testing.assert_close(a.class_logits, b.class_logits)


def test_heatmap_options_need_heatmap_queries():
    from letvic.errors import ConfigError

    base = tiny()
    with pytest.raises(ConfigError, match="query_init=bev_heatmap"):
        replace(base, decoder=replace(base.decoder, heatmap_offset=True))


def test_fine_bev_heatmap_and_decoder_read_the_vehicle_level_resolution():
    from letvic.errors import ConfigError

    base = tiny()  # a 16 x 16 BEV (6.4 m cells) under the vehicle's 32 x 32 finest level (3.2 m)
    cfg = replace(base, encoder=replace(base.encoder, bev_shape=(16, 16)),
                  decoder=replace(base.decoder, query_init=QueryInit.BEV_HEATMAP, fine_bev=True, heatmap_offset=True))
    torch.manual_seed(0)
    model = LETVIC(cfg)
    matcher = ClipMatcher(cfg.loss, cfg.num_classes, cfg.encoder)
    matcher.start_clip()
    out = model.step(_frame(), model.initial_state(), matcher)
    # the vehicle's finest FPN level: canvas / first stride
    g = cfg.vehicle_pillars.grid
    fine = (g.height // cfg.trunk.stage_strides[0], g.width // cfg.trunk.stage_strides[0])
    loss = matcher.clip_loss()
    assert loss.heatmap > 0 and loss.offset > 0
    assert out.bev.shape[1] == cfg.encoder.bev_shape[0] * cfg.encoder.bev_shape[1]  # TSA keeps the coarse BEV
    sides = model.side_features(model.prepare(_frame(), model.initial_state()))
    bev = model.encode_bev(model.prepare(_frame(), model.initial_state()), model.initial_state(), sides)
    dec_map, shape = model.decoder_map(bev, sides)
    assert shape == fine == (32, 32) and dec_map.shape == (1, 32 * 32, cfg.encoder.embed_dims)
    loss.total.backward()
    assert model.fine_bev.proj.weight.grad.abs().sum() > 0
    # a vehicle range other than the BEV's is refused
    with pytest.raises(ConfigError, match="fine_bev"):
        replace(cfg, encoder=replace(cfg.encoder, bev_range=(-40.0, -40.0, -5.0, 40.0, 40.0, 3.0)))
