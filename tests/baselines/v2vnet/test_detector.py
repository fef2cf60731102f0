"""V2VNet on the fixture: shapes, the message (bytes, round trip), the warp of the infrastructure node by a
known pose, a missing infrastructure frame (a one-node graph), bad configurations, a one-clip overfit."""

from dataclasses import replace
from pathlib import Path

import pytest
import torch

from letvic.baselines.pointpillars import FusionMode
from letvic.baselines.pointpillars import preset as pp_preset
from letvic.baselines.v2vnet import V2VNet, V2VNetConfig, V2VNetMessage, preset
from letvic.data.spd_reader import SPDDataset
from letvic.errors import ConfigError, DataFormatError

FIXTURE = Path(__file__).resolve().parents[2] / "fixtures" / "spd_mini"


@pytest.fixture(scope="module")
def val():
    return SPDDataset(FIXTURE, split="val")  # frame 1 has no infrastructure sweep


def test_shapes_and_the_message(val):
    torch.manual_seed(0)
    model = V2VNet(preset("tiny")).eval()
    model.reset()
    inputs = model.prepare(val[0], with_gt=False)
    veh, inf = model._maps(inputs)
    assert veh.shape == inf.shape == (1, 32, 32, 32)
    assert model.fused_map(inputs).shape == (1, 32, 32, 32)
    msg = model.last_message
    assert msg.state.shape == (1, 16, 16, 16) and msg.timestamp == pytest.approx(val[0].infrastructure.timestamp)
    blob = msg.to_bytes()
    assert 16 * 16 * 16 * 4 < len(blob) < 16 * 16 * 16 * 4 + 300
    back = V2VNetMessage.from_bytes(blob)
    assert torch.equal(back.state, msg.state) and back.timestamp == pytest.approx(msg.timestamp)
    with pytest.raises(DataFormatError, match="V2VNet message"):
        V2VNetMessage.from_bytes(b"\x08" + bytes(20))
    assert "node state, 16 x 16 x 16" in msg.summary


def test_the_infrastructure_node_is_warped_by_its_pose(val):
    """Moving the infrastructure by 200 m (out of range) makes the fusion ignore it: the same output as a frame
    without it; at its own pose it changes the output."""
    torch.manual_seed(0)
    model = V2VNet(preset("tiny")).eval()
    inputs = model.prepare(val[0], with_gt=False)
    far = replace(inputs, T_inf_from_veh=inputs.T_inf_from_veh.clone())
    far.T_inf_from_veh[0, 0, 3] -= 200.0  # the vehicle 200 m further from the roadside unit
    alone = replace(inputs, infrastructure_points=None, T_inf_from_veh=None, infrastructure_time_offset_s=None)
    with torch.no_grad():
        a, b, c = model.fused_map(inputs), model.fused_map(far), model.fused_map(alone)
    assert torch.allclose(b, c, atol=1e-5) and not torch.allclose(a, c, atol=1e-3)


def test_missing_infrastructure_frame_is_vehicle_only(val):
    torch.manual_seed(0)
    model = V2VNet(preset("tiny")).eval()
    frame = val[1]
    assert frame.infrastructure is None and model.vehicle_only(frame) and not model.vehicle_only(val[0])
    model.detect(val[0])
    assert model.last_message is not None
    model.detect(frame)
    assert model.last_message is None  # nothing received this frame
    assert torch.isfinite(V2VNet(preset("tiny")).loss(frame).total)


def test_bad_configurations_are_config_errors():
    with pytest.raises(ConfigError, match="v2vnet.detector.fusion"):
        V2VNetConfig(detector=pp_preset("tiny", FusionMode.LATE))
    for key, value in (("rounds", 0), ("state_channels", -1), ("kernel", 2), ("kernel", True)):
        with pytest.raises(ConfigError, match=f"v2vnet.{key}"):
            replace(preset("tiny"), **{key: value})
    with pytest.raises(ConfigError, match="aggregation"):
        replace(preset("tiny"), aggregation="sum")
    with pytest.raises(ConfigError, match="unknown PointPillars preset"):
        preset("huge")


def test_one_clip_overfit(val, overfit):
    """A tiny V2VNet learns one fixture frame with its infrastructure sweep: 9 steps take off 40 % of the loss."""
    losses = overfit(lambda: V2VNet(preset("tiny")), val[0], 9)
    assert losses[-1] < 0.6 * losses[0], losses


@pytest.mark.slow
def test_one_clip_overfit_long(val, overfit):
    """40 steps: the loss falls below a fifth."""
    losses = overfit(lambda: V2VNet(preset("tiny")), val[0], 40, lr=3e-3)
    assert losses[-1] < 0.2 * losses[0], losses[::10]
