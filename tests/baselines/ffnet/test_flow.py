"""FFNet's first-order extrapolation and the self-supervised flow objective on hand-built map sequences:
a moving blob is predicted where it will be."""

import pytest
import torch

from letvic.baselines.ffnet.config import CompressorConfig
from letvic.baselines.ffnet.flow import FlowGenerator, extrapolate, flow_loss
from letvic.models.config import TrunkConfig


def blob(x: float, y: float = 16.0, size: int = 32, sigma: float = 3.0, channels: int = 4,
         floor: float = 0.05) -> torch.Tensor:
    """(1, C, size, size) Gaussian blob centred at column x, row y (cells), on a constant floor."""
    rows, cols = torch.meshgrid(torch.arange(size, dtype=torch.float32), torch.arange(size, dtype=torch.float32),
                                indexing="ij")
    g = torch.exp(-((cols - x) ** 2 + (rows - y) ** 2) / (2 * sigma**2))
    return (floor + g)[None, None].expand(1, channels, size, size).clone()


def peak_column(features: torch.Tensor) -> float:
    """Column of the intensity-weighted centre of the part above half the maximum (sub-cell)."""
    m = features[0].mean(0)
    w = (m - 0.5 * m.max()).clamp_min(0)
    cols = torch.arange(m.shape[1], dtype=torch.float32)
    return float((w.sum(0) * cols).sum() / w.sum())


def test_first_order_extrapolation_puts_a_moving_blob_ahead():
    f0, f1 = blob(10.0), blob(11.0)  # 1 cell per frame to the right
    flow = f1 - f0  # the ideal flow per (t1 - t0)
    for frames_ahead in (1, 2):
        future = blob(11.0 + frames_ahead)
        pred = extrapolate(f1, flow, frames_ahead)
        # where it will be, to first order (the linear form lags a little as the step grows)
        assert peak_column(pred) == pytest.approx(11.0 + frames_ahead, abs=0.4 * frames_ahead)
        cos = lambda a: float(torch.nn.functional.cosine_similarity(a.flatten(1), future.flatten(1)))  # noqa: E731
        assert cos(pred) > cos(f1)  # closer to the future map than the stale map is
    assert torch.equal(extrapolate(f1, flow, 0.0), f1)  # no latency: the map itself
    # renormalised: the prediction keeps the mean of F(t1)
    assert float(extrapolate(f1, 3 * flow, 2.0).mean()) == pytest.approx(float(f1.mean()), rel=1e-5)


def test_flow_loss_is_zero_on_the_target_and_grows_with_the_angle():
    target = blob(12.0)
    assert float(flow_loss(target.clone(), target)) == pytest.approx(0.0, abs=1e-6)
    assert float(flow_loss(blob(11.0), target)) < float(flow_loss(blob(8.0), target))
    ortho = torch.zeros_like(target)
    ortho[0, 0, 0, 0] = 1.0
    t = torch.zeros_like(target)
    t[0, 0, 0, 1] = 1.0
    assert float(flow_loss(ortho, t)) == pytest.approx(1.0)  # cos 0


def test_an_untrained_flow_generator_predicts_no_change():
    gen = FlowGenerator(4, TrunkConfig(stage_channels=(8, 8, 8), stage_layers=(1, 1, 1), fpn_channels=4,
                                       extra_levels=0), CompressorConfig(latent_channels=2, hidden_channels=4))
    canvas = torch.rand(1, 4, 32, 32)
    flow = gen.decode(gen(canvas, canvas))
    assert flow.shape == (1, 4, 16, 16) and float(flow.detach().abs().max()) == 0.0
