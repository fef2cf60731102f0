"""The model split at its message boundary gives what ``letvic track`` gives (float32: to float rounding of the
trunk batching; float16 features: to their rounding)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from letvic.data.formats import open_dataset
from letvic.engine.inference import track_dataset
from letvic.engine.trainer import load_model
from letvic.runtime.guard import MessageGuard
from letvic.runtime.keys import SigningKey
from letvic.runtime.message import FeatureDtype, SequenceCounter, encode, model_id
from letvic.runtime.split import roadside_features, roadside_shapes, vehicle_inputs
from letvic.runtime.tracker import VehicleTracker

from .conftest import FIXTURE

SHIPPED = Path(__file__).resolve().parents[2] / "src" / "letvic" / "assets" / "models" / "letvic_small.safetensors"


def split_run(model, dataset, dtype):
    """Both halves in one process, the roadside features through a signed message of ``dtype`` (encoded, parsed,
    verified and decoded as the vehicle does)."""
    key = SigningKey.generate()
    guard = MessageGuard([key.trusted()], model_id(model), roadside_shapes(model))
    counter = SequenceCounter()
    tracker = VehicleTracker(model)
    frames = []
    for frame in dataset:
        received = None
        if frame.infrastructure is not None:
            data = encode(roadside_features(model, frame.infrastructure), key, counter.next(), model_id(model),
                          FeatureDtype.FLOAT16 if dtype is torch.float16 else FeatureDtype.FLOAT32)
            received = guard.admit(data).features()
        frames.append(tracker.step(frame.vehicle, received, frame.system_error_offset))
    assert guard.accepted == sum(f.infrastructure is not None for f in dataset)
    return frames


def assert_same_tracks(offline, split, centre_m, score):
    assert [f.frame_id for f in offline] == [f.tracking.frame_id for f in split]
    for a, b in zip(offline, (f.tracking for f in split)):
        assert list(a.track_id) == list(b.track_id), a.frame_id
        assert list(a.class_name) == list(b.class_name), a.frame_id
        np.testing.assert_allclose(b.boxes.center, a.boxes.center, atol=centre_m, rtol=0)
        np.testing.assert_allclose(b.boxes.size, a.boxes.size, atol=centre_m, rtol=0)
        np.testing.assert_allclose(b.score, a.score, atol=score, rtol=0)


@pytest.mark.parametrize("latency_frames", [0, 1])
def test_the_two_halves_give_the_tracks_of_letvic_track(tiny_model, latency_frames):
    ds = open_dataset(FIXTURE, latency_frames=latency_frames)
    offline = track_dataset(tiny_model, ds, progress=False)
    total = sum(len(f.boxes) for f in offline.tracking)
    assert total > 100  # the reporting tiny model: every query is a track
    split32 = split_run(tiny_model, ds, torch.float32)
    assert sum(f.fused for f in split32) == offline.frames - offline.vehicle_only_frames
    assert_same_tracks(offline.tracking, split32, centre_m=1e-4, score=1e-5)
    assert_same_tracks(offline.tracking, split_run(tiny_model, ds, torch.float16), centre_m=2e-2, score=2e-3)


def test_a_real_model_gives_the_same_tracks_and_detections_through_a_float16_message():
    model = load_model(SHIPPED)
    ds = open_dataset(FIXTURE, latency_frames=1)
    offline = track_dataset(model, ds, progress=False)
    assert sum(len(f.boxes) for f in offline.tracking) > 0
    assert_same_tracks(offline.tracking, split_run(model, ds, torch.float32), centre_m=1e-4, score=1e-5)
    split = split_run(model, ds, torch.float16)  # measured here: 1e-4 m, 8e-5 in score at most
    assert_same_tracks(offline.tracking, split, centre_m=5e-3, score=1e-3)
    for a, b in zip(offline.detection, (f.detection for f in split)):
        assert len(a.boxes) == len(b.boxes)
    # the roadside features matter: without them the detections differ
    alone = VehicleTracker(model)
    scores = [alone.step(f.vehicle, None).detection.score for f in ds]
    assert any(len(a) != len(b.score) or not np.allclose(a, b.score, atol=1e-3)
               for a, b in zip(scores, offline.detection))


def test_vehicle_inputs_carry_the_calibration_and_the_age_the_reader_gives(tiny_model):
    ds = open_dataset(FIXTURE, latency_frames=1)
    frame = next(f for f in ds if f.infrastructure is not None)
    state = tiny_model.initial_state()
    offline = tiny_model.prepare(frame, state, with_gt=False)
    received = roadside_features(tiny_model, frame.infrastructure)
    split = vehicle_inputs(tiny_model, frame.vehicle, state, received, frame.system_error_offset)
    assert split.infrastructure_points is None and len(split.infrastructure_levels) == tiny_model.cfg.trunk.num_levels
    torch.testing.assert_close(split.T_inf_from_veh, offline.T_inf_from_veh, rtol=0, atol=1e-6)
    torch.testing.assert_close(split.infrastructure_time_offset_s, offline.infrastructure_time_offset_s)
    assert float(split.infrastructure_time_offset_s) > 0.05  # one frame late
    alone = vehicle_inputs(tiny_model, frame.vehicle, state, None)
    assert alone.infrastructure_levels is None and alone.T_inf_from_veh is None


def test_a_let_v_model_has_no_roadside_half():
    from letvic.models.config import preset
    from letvic.models.letvic import LETVIC

    cfg = replace(preset("tiny"), use_infrastructure=False)
    with pytest.raises(ValueError, match="no roadside half"):
        LETVIC(cfg).roadside_features(torch.zeros(3, 4))
