"""The BEV drawing: ``letvic show`` writes a non-empty PNG; optional predictions and missed GT draw."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from letvic.sim.config import SimConfig
from letvic.sim.simulate import simulate


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    base = SimConfig()
    cfg = SimConfig(
        sequences=1, seconds=0.3, warmup_s=10.0,
        vehicle_lidar=dataclasses.replace(base.vehicle_lidar, beams=16, azimuth_res_deg=0.5),
        infrastructure_lidar=dataclasses.replace(base.infrastructure_lidar, beams=24, azimuth_res_deg=0.3),
    )
    out = tmp_path_factory.mktemp("sim") / "root"
    simulate(out, cfg, progress=False)
    return out


def _image(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def test_show_writes_a_non_empty_png(root, tmp_path, capsys):
    from letvic.cli import main

    png = tmp_path / "bev.png"
    assert main(["show", str(root), "--frame", "1", "--out", str(png), "--extent", "160"]) == 0
    assert "wrote" in capsys.readouterr().out
    img = _image(png)
    assert img.shape[0] > 300 and img.shape[1] > 300
    # both point-cloud colours and the GT colour are present, not just a blank canvas
    flat = img.reshape(-1, 3).astype(int)
    assert len(np.unique(flat, axis=0)) > 20
    for rgb in ((0x1f, 0x77, 0xb4), (0xff, 0x7f, 0x0e), (0x2c, 0xa0, 0x2c)):
        assert (np.abs(flat - rgb).sum(axis=1) < 40).sum() > 20, rgb


def test_show_rejects_an_unknown_frame(root, tmp_path, capsys):
    from letvic.cli import main

    assert main(["show", str(root), "--frame", "999999", "--out", str(tmp_path / "x.png")]) == 1
    assert "not a cooperative vehicle frame" in capsys.readouterr().err


def test_plot_frame_with_predictions_and_missed_gt(root, tmp_path):
    from letvic.data.spd_reader import SPDDataset
    from letvic.geometry.boxes import Boxes3D
    from letvic.viz.bev import plot_frame

    frame = SPDDataset(root)[0]
    gt = frame.gt.boxes
    assert len(gt) >= 2
    pred = Boxes3D(gt.center + 0.5, gt.size, gt.yaw, None, gt.frame)
    missed = np.zeros(len(gt), dtype=bool)
    missed[::2] = True
    a = plot_frame(frame, tmp_path / "plain.png", extent_m=160.0)  # every GT box in view
    b = plot_frame(frame, tmp_path / "pred.png", predictions=pred,
                   prediction_track_ids=np.array([f"{i}" for i in range(len(pred))]), missed_gt=missed,
                   extent_m=160.0)
    img_a, img_b = _image(a), _image(b)
    def red(img):  # pure red (the missed GT), not tab20's red
        return int(((img[..., 0] > 240) & (img[..., 1] < 40) & (img[..., 2] < 40)).sum())

    assert red(img_b) > red(img_a) + 10
    assert img_a.shape == img_b.shape and not np.array_equal(img_a, img_b)  # labels stay inside the axes
