"""VehicleOnly: a cooperative dataset without its infrastructure side, and ``letvic track --no-infrastructure``."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import torch

from letvic.cli import main
from letvic.data.spd_reader import SPDDataset
from letvic.data.vehicle_only import VehicleOnly
from letvic.engine.checkpoint import save_weights
from letvic.models.config import tiny
from letvic.models.letvic import LETVIC
from letvic.overrides import to_dict

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def test_every_frame_loses_its_infrastructure_and_keeps_the_rest():
    ds = SPDDataset(FIXTURE, split=None, latency_frames=1)
    view = VehicleOnly(ds)
    assert len(view) == len(ds) and view.sequences() == ds.sequences() and view.root == ds.root
    with_inf = [i for i in range(len(ds)) if ds[i].infrastructure is not None]
    assert with_inf  # the fixture pairs most frames
    for i in range(len(ds)):
        a, b = ds[i], view[i]
        assert b.infrastructure is None and b.T_veh_from_inf is None and b.latency_s == 0.0
        assert b.frame_id == a.frame_id and b.latency_frames == a.latency_frames
        np.testing.assert_array_equal(b.vehicle.points, a.vehicle.points)
        np.testing.assert_array_equal(b.gt.boxes.center, a.gt.boxes.center)
        assert list(b.gt.track_id) == list(a.gt.track_id)
    again = pickle.loads(pickle.dumps(view))  # a DataLoader worker may need it
    assert len(again) == len(view) and again[0].infrastructure is None


def test_track_without_infrastructure_runs_every_frame_vehicle_only(tmp_path, capsys):
    torch.manual_seed(0)
    model = LETVIC(tiny())
    ckpt = tmp_path / "m.safetensors"
    save_weights(ckpt, model.state_dict(), {"model": to_dict(model.cfg)})
    args = ["track", "--checkpoint", str(ckpt), "--data", str(FIXTURE), "--split", "train", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "a.json")]) == 0
    with_link = capsys.readouterr().out
    assert main([*args, "--out", str(tmp_path / "b.json"), "--no-infrastructure"]) == 0
    without = capsys.readouterr().out

    def counts(text: str) -> tuple[int, int]:
        frames = int(text.split("tracked ")[1].split(" frames")[0])
        return frames, int(text.split("LET-V model): ")[1].split(";")[0])

    frames, vehicle_only = counts(without)
    assert frames > 0 and vehicle_only == frames
    frames_with, vehicle_only_with = counts(with_link)
    assert frames_with == frames and vehicle_only_with < frames
