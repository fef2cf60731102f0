"""Lifecycle search on the fixture: one run per grid point, best first, the checkpoint copy carries it."""

from pathlib import Path

import pytest
import torch

from letvic.engine.checkpoint import load_weights, save_weights
from letvic.engine.lifecycle_search import grid_points, search_lifecycle, with_tracking
from letvic.engine.trainer import load_model
from letvic.errors import ConfigError
from letvic.models.config import TrackingConfig, tiny
from letvic.models.letvic import LETVIC
from letvic.overrides import to_dict

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def test_grid_points_vary_only_the_given_fields():
    pts = grid_points(TrackingConfig(), {"birth_score": [0.3, 0.5], "max_misses": [3, 7]})
    assert len(pts) == 4 and {(p.birth_score, p.max_misses) for p in pts} == {(0.3, 3), (0.3, 7), (0.5, 3), (0.5, 7)}
    assert all(p.report_score == TrackingConfig().report_score for p in pts)
    assert all(isinstance(p.max_misses, int) for p in pts)
    with pytest.raises(ConfigError, match="train_keep_iou"):
        grid_points(TrackingConfig(), {"train_keep_iou": [0.3]})


def test_grid_points_take_the_refresh_switch_as_0_or_1():
    pts = grid_points(TrackingConfig(), {"refresh_score": [0, 1], "refresh_min_m": [3]})
    assert [p.refresh_score for p in pts] == [False, True] and all(p.refresh_score in (False, True) for p in pts)
    assert all(p.refresh_min_m == 3.0 for p in pts)
    with pytest.raises(ConfigError, match="refresh_score is a switch"):
        grid_points(TrackingConfig(), {"refresh_score": [0.5]})


def test_search_tracks_once_per_point_sorts_and_restores(tmp_path):
    torch.manual_seed(0)
    model = LETVIC(tiny())
    with torch.no_grad():  # every query scores ~0.5: births depend on the threshold
        for head in model.heads.cls:
            head.out.bias.fill_(0.0)
    before = model.cfg
    trials = search_lifecycle(model, FIXTURE, "train", {"birth_score": [0.2, 0.99]})
    assert len(trials) == 2 and model.cfg == before
    assert trials[0].amota >= trials[1].amota
    by_birth = {t.tracking.birth_score: t for t in trials}
    # a birth threshold no query reaches gives no track at all, a low one some
    assert by_birth[0.99].boxes_per_frame == 0 and by_birth[0.99].amota == 0.0
    assert by_birth[0.2].boxes_per_frame > 0
    with pytest.raises(ConfigError, match="no sequence"):
        search_lifecycle(model, FIXTURE, "test", {"birth_score": [0.2]})
    # the copy carries the chosen lifecycle; the tensors are the same
    ckpt = tmp_path / "m.safetensors"
    save_weights(ckpt, model.state_dict(), {"model": to_dict(model.cfg)})
    chosen = trials[0].tracking
    with_tracking(ckpt, chosen, tmp_path / "tuned.safetensors")
    tuned = load_model(tmp_path / "tuned.safetensors")
    assert tuned.cfg.tracking == chosen
    a, b = load_weights(ckpt)[0], load_weights(tmp_path / "tuned.safetensors")[0]
    assert all(torch.equal(a[k], b[k]) for k in a)
