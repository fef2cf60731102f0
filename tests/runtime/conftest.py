"""Shared fixtures of the runtime tests: a tiny model that reports every query, its checkpoint, the fixture root."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch

from letvic.engine.checkpoint import save_weights
from letvic.models.config import preset
from letvic.models.letvic import LETVIC
from letvic.overrides import to_dict

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def reporting_tiny_model(seed: int = 0) -> LETVIC:
    """The tiny preset, randomly initialised, whose lifecycle births and reports every query (so that tracks,
    their ids and their boxes are compared, not empty lists)."""
    cfg = preset("tiny")
    cfg = replace(cfg, tracking=replace(cfg.tracking, birth_score=0.0, report_score=0.0, miss_score=0.0))
    torch.manual_seed(seed)
    return LETVIC(cfg).eval()


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """A weights file of :func:`reporting_tiny_model` as training writes one."""
    model = reporting_tiny_model()
    path = tmp_path_factory.mktemp("runtime_model") / "tiny.safetensors"
    save_weights(path, model.state_dict(), {"model": to_dict(model.cfg)})
    return path


@pytest.fixture
def tiny_model() -> LETVIC:
    return reporting_tiny_model()


def _sequence(seq: int, frames: int, points: int, t0: float):
    """One straight-driving sequence: random points, two objects, infrastructure sweeps 30 ms before the vehicle's."""
    import numpy as np

    from letvic.data.structures import AgentFrame, AgentRole, CooperativePair, ObjectLabels, SequenceRecord
    from letvic.geometry.boxes import Boxes3D
    from letvic.geometry.transforms import invert, make_transform, rotation_z

    rng = np.random.default_rng(seq)
    T_inf = make_transform(rotation_z(-1.0), [120.0, 40.0, 6.0])
    sid, iid = f"{seq:04d}", f"{seq + 50:04d}"
    vehicle, infra, pairs = [], [], []
    for k in range(frames):
        T_w_n = make_transform(rotation_z(0.3), [100.0 + 0.5 * k, 50.0, 2.0])
        T_n_l = make_transform(rotation_z(0.0), [0.5, 0.0, 1.5])
        world = Boxes3D(np.array([[110.0, 52.0 + 0.2 * k, 1.0], [125.0, 45.0, 1.0]]), np.array([[4.5, 1.9, 1.6]] * 2),
                        np.array([0.1, 1.0]), frame="world")
        labels = ObjectLabels(world.transform(invert(T_w_n @ T_n_l), "vehicle_lidar"), spd_type=["Car", "Car"],
                              track_id=["000001", "000002"])
        pts = np.concatenate([rng.uniform([0, -40, -2], [60, 40, 2], size=(points, 3)),
                              rng.uniform(0, 255, size=(points, 1))], 1).astype(np.float32)
        vid, fid = f"{seq * 1000 + k:06d}", f"{seq * 1000 + 500 + k:06d}"
        vehicle.append(AgentFrame(AgentRole.VEHICLE, vid, sid, t0 + 0.1 * k, pts, T_w_n, T_n_l, labels))
        inf_labels = ObjectLabels(world.transform(invert(T_inf), "infrastructure_lidar"), spd_type=["Car", "Car"],
                                  track_id=["000501", "000502"])
        infra.append(AgentFrame(AgentRole.INFRASTRUCTURE, fid, iid, t0 + 0.1 * k - 0.03, pts[::-1].copy(), T_inf,
                                labels=inf_labels))
        coop = ObjectLabels(labels.boxes, spd_type=["Car", "Car"], track_id=["000901", "000902"],
                            from_side=["veh_inf"] * 2, veh_track_id=["000001", "000002"],
                            inf_track_id=["000501", "000502"])
        pairs.append(CooperativePair(vid, fid, (0.1, -0.2), coop))
    return SequenceRecord(sid, iid, vehicle, infra, pairs)


def write_stream_root(root: Path, sequences: int = 2, frames: int = 20, points: int = 800) -> Path:
    """An SPD root of ``sequences`` sequences of ``frames`` sweeps at 10 Hz per side, all in the val split."""
    from letvic.data.spd_writer import SPDWriter
    from letvic.data.structures import DatasetSplit

    with SPDWriter(root) as writer:
        ids = []
        for s in range(sequences):
            record = _sequence(s + 1, frames, points, 1626155000.0 + 1000.0 * s)
            writer.add_sequence(record)
            ids.append(record.sequence_id)
        writer.finish(DatasetSplit(val=ids))
    return root


@pytest.fixture(scope="session")
def stream_root(tmp_path_factory) -> Path:
    """Two sequences of 20 frames (2 s each at 10 Hz), every pair with its infrastructure sweep."""
    return write_stream_root(tmp_path_factory.mktemp("stream") / "root")


@pytest.fixture(scope="session")
def short_root(tmp_path_factory) -> Path:
    """One sequence of 20 frames (2 s at 10 Hz): the fault tests' replay."""
    return write_stream_root(tmp_path_factory.mktemp("short") / "root", sequences=1)


@pytest.fixture(scope="session")
def long_root(tmp_path_factory) -> Path:
    """One sequence of 80 frames (8 s at 10 Hz): long enough to kill and restart a roadside process in it."""
    return write_stream_root(tmp_path_factory.mktemp("long") / "root", sequences=1, frames=80, points=400)
