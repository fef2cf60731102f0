"""FFNet on the fixture: shapes of every part, the message (bytes, round trip), a missing infrastructure
frame (vehicle-only), the flow used only in stage FLOW, bad configurations, a one-clip overfit."""

from dataclasses import replace
from pathlib import Path

import pytest
import torch

from letvic.baselines.ffnet import FFNet, FFNetMessage, FFNetStage, preset
from letvic.baselines.ffnet.config import CompressorConfig, FFNetConfig
from letvic.baselines.ffnet.training import FlowForward
from letvic.baselines.pointpillars import FusionMode
from letvic.baselines.pointpillars import preset as pp_preset
from letvic.data.spd_reader import SPDDataset
from letvic.data.structures import Clip
from letvic.errors import ConfigError, DataFormatError

FIXTURE = Path(__file__).resolve().parents[2] / "fixtures" / "spd_mini"


@pytest.fixture(scope="module")
def val():
    return SPDDataset(FIXTURE, split="val")  # frame 1 has no infrastructure sweep


@pytest.fixture(scope="module")
def train_frames():
    ds = SPDDataset(FIXTURE, split="train")  # 4 consecutive frames, each with its sweep
    return [ds[i] for i in range(len(ds))]


def test_shapes_and_the_message(train_frames):
    torch.manual_seed(0)
    model = FFNet(preset("tiny", FFNetStage.FLOW)).eval()
    inputs = model.prepare(train_frames[1], with_gt=False)
    canvas = model.infrastructure.canvas(inputs.infrastructure_points)
    assert canvas.shape == (1, 16, 64, 64)  # tiny: 1.6 m pillars over 102.4 m
    feats = model.infrastructure.features(canvas)
    assert feats.shape == (1, 32, 32, 32)  # the head grid (stride 2)
    latent = model.compressor.encode(feats)
    assert latent.shape == (1, 12, 16, 16) and model.compressor.decode(latent).shape == feats.shape
    model.reset()
    model.detect(train_frames[0])
    first = model.last_message
    assert first.latent_flow is None  # no earlier sweep yet: only the map is sent
    model.detect(train_frames[1])
    msg = model.last_message
    assert msg.latent_flow.shape == (1, 12, 16, 16) and msg.pair_gap_s == pytest.approx(0.1, abs=0.02)
    blob = msg.to_bytes()
    # what is sent: two 12 x 16 x 16 float32 latents and a small header
    assert 2 * 12 * 16 * 16 * 4 < len(blob) < 2 * 12 * 16 * 16 * 4 + 400
    assert len(msg.to_bytes(torch.float16)) < 0.55 * len(blob)
    back = FFNetMessage.from_bytes(blob)
    assert torch.equal(back.latent_map, msg.latent_map) and torch.equal(back.latent_flow, msg.latent_flow)
    assert back.timestamp == pytest.approx(msg.timestamp) and back.pair_gap_s == pytest.approx(msg.pair_gap_s)
    with pytest.raises(DataFormatError, match="FFNet message"):
        FFNetMessage.from_bytes(b"not a message")
    side = model(inputs)
    assert side.head.cls_logits.shape == (1, 32 * 32 * model.detector_cfg.anchors.per_location)


def test_the_full_size_message_is_near_the_releases():
    """``small``: 12 x 32 x 32 latents, map + flow, float32: about 98 kB, within 2x of the release's 1.24e5 B."""
    cfg = preset("small", FFNetStage.FLOW)
    rows, cols = cfg.detector.vehicle_pillars.grid.shape
    h, w = rows // cfg.detector.head_stride // 2, cols // cfg.detector.head_stride // 2
    msg = FFNetMessage(torch.zeros(1, cfg.compressor.latent_channels, h, w),
                       torch.zeros(1, cfg.compressor.latent_channels, h, w), 1.0, 0.1)
    assert 1.24e5 / 2 < len(msg.to_bytes()) < 2 * 1.24e5


def test_missing_infrastructure_frame_is_vehicle_only(val):
    torch.manual_seed(0)
    model = FFNet(preset("tiny")).eval()
    frame = val[1]
    assert frame.infrastructure is None and model.vehicle_only(frame) and not model.vehicle_only(val[0])
    inputs = model.prepare(frame, with_gt=False)
    veh = model.vehicle(inputs.vehicle_points)
    expected = model.fusion(veh, None, None)
    assert torch.equal(model.fused_map(inputs), expected) and model.last_message is None
    # the same path as an infrastructure map that covers nothing
    zeros = torch.zeros_like(veh)
    # (a different convolution input layout on CPU - channels-last maps with NCHW zeros - so not bit-equal)
    torch.testing.assert_close(expected, model.fusion(veh, zeros, torch.zeros_like(veh[:, :1])), atol=1e-6, rtol=1e-5)
    assert len(model.detect(frame)) >= 0
    loss = FFNet(preset("tiny")).loss(frame)  # trains on it too
    assert torch.isfinite(loss.total)


def test_the_flow_is_used_only_in_stage_flow(train_frames):
    torch.manual_seed(0)
    fusion = FFNet(preset("tiny", FFNetStage.FUSION)).eval()
    flow = FFNet(preset("tiny", FFNetStage.FLOW)).eval()
    flow.load_state_dict(fusion.state_dict())
    with torch.no_grad():  # a non-zero flow: stage FLOW's output changes, stage FUSION's cannot
        flow.flow.compressor.decoder[-1].bias.fill_(0.5)
    for m in (fusion, flow):
        m.reset()
        m.detect(train_frames[0])
    frame = train_frames[1]
    inputs = fusion.prepare(frame, with_gt=False)
    a, b = fusion.fused_map(inputs), flow.fused_map(inputs)
    assert fusion.last_message.latent_flow is None and flow.last_message.latent_flow is not None
    assert not torch.allclose(a, b)
    # stage FLOW trains the flow generator alone; the rest stays in eval mode without gradients
    flow.train()
    assert flow.flow.training and not flow.vehicle.training and not flow.head.training
    assert all(p.requires_grad == n.startswith("flow.") for n, p in flow.named_parameters())


def test_flow_forward_is_self_supervised_and_skips_a_clip_without_three_sweeps(train_frames, val):
    torch.manual_seed(0)
    model = FFNet(preset("tiny", FFNetStage.FLOW))
    model.train()
    loss, stats = FlowForward(model)(Clip("0000", train_frames[:3]))
    assert loss.requires_grad and 0.0 <= float(loss.detach()) <= 4.0 and stats["skipped"] == 0.0
    assert stats["cos_predicted"] == pytest.approx(stats["cos_stale"], abs=1e-5)  # untrained flow: no change
    loss.backward()
    assert model.flow.compressor.decoder[-1].weight.grad is not None and model.head.cls.weight.grad is None
    loss, stats = FlowForward(model)(Clip("0001", [val[i] for i in range(3)]))  # a frame without its sweep
    assert float(loss.detach()) == 0.0 and stats["skipped"] == 1.0


def test_bad_configurations_are_config_errors():
    with pytest.raises(ConfigError, match="ffnet.detector.fusion"):
        FFNetConfig(detector=pp_preset("tiny", FusionMode.EARLY))
    with pytest.raises(ConfigError, match="ffnet.compressor.latent_channels"):
        FFNetConfig(detector=pp_preset("tiny", FusionMode.INTERMEDIATE), compressor=CompressorConfig(latent_channels=0))
    with pytest.raises(ConfigError, match="must divide by 64"):
        FFNetConfig(detector=pp_preset("tiny", FusionMode.INTERMEDIATE), compressor=CompressorConfig(downsample=6))
    with pytest.raises(ConfigError, match="max_flow_ratio"):
        replace(preset("tiny"), max_flow_ratio=float("nan"))
    with pytest.raises(ConfigError, match="unknown FFNet stage"):
        preset("tiny", "three")
    with pytest.raises(ConfigError, match="unknown PointPillars preset"):
        preset("huge")


def test_one_clip_overfit(val, overfit):
    """A tiny FFNet learns one fixture frame with its infrastructure sweep: 8 steps take off 40 % of the loss."""
    losses = overfit(lambda: FFNet(preset("tiny")), val[0], 8)
    assert losses[-1] < 0.6 * losses[0], losses


@pytest.mark.slow
def test_one_clip_overfit_long(val, overfit):
    """40 steps: the loss falls below a fifth."""
    losses = overfit(lambda: FFNet(preset("tiny")), val[0], 40, lr=3e-3)
    assert losses[-1] < 0.2 * losses[0], losses[::10]
