"""The message codec: quantisation bounds, the round trip inside the model against encode / decode, the
straight-through gradients, the rebuilt levels, the PCA start."""

from dataclasses import replace

import pytest
import torch

from letvic.errors import ConfigError
from letvic.models.codec import MessageCodec
from letvic.models.codec_config import MessageConfig, Quantisation, describe, message_preset
from letvic.models.codec_quantise import dequantise, quantise
from letvic.models.config import tiny

SHAPES = [(16, 16), (8, 8), (4, 4), (2, 2)]


def _levels(seed=0, c=8):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(1, c, h, w, generator=g) * 3 for h, w in SHAPES]


def test_int8_round_trip_within_half_a_scale():
    x = torch.randn(5, 300, generator=torch.Generator().manual_seed(1)) * torch.tensor([1, 10, 0.1, 3, 0])[:, None]
    q = quantise(x, Quantisation.INT8)
    assert q.values.dtype == torch.int8 and q.scales.shape == (5,)
    err = (dequantise(q) - x).abs().amax(dim=1)
    assert torch.all(err <= q.scales / 2 + 1e-6)
    assert float(q.scales[4]) == 1.0 and torch.all(dequantise(q)[4] == 0)  # an all-zero channel


def test_float16_round_trip_within_half_an_ulp():
    x = torch.randn(3, 100, generator=torch.Generator().manual_seed(2)) * 100
    err = (dequantise(quantise(x, Quantisation.FLOAT16)) - x).abs()
    assert torch.all(err <= x.abs() * 2.0 ** -11 + 1e-7)
    assert float(dequantise(quantise(torch.tensor([[1e6]]), Quantisation.FLOAT16))) == 65504.0


@pytest.mark.parametrize("cfg", [MessageConfig(quantisation=Quantisation.INT8),
                                 MessageConfig(bottleneck_channels=3, quantisation=Quantisation.FLOAT16),
                                 MessageConfig(bottleneck_channels=3, quantisation=Quantisation.INT8,
                                               sparsity_threshold=0.5, levels=(0, 2))])
def test_eval_forward_is_decode_of_encode(cfg):
    codec = MessageCodec(cfg, 8, 4).eval()
    if codec.bottleneck is not None:
        torch.nn.init.normal_(codec.bottleneck.confidence[0].weight, std=1.0)
    levels = _levels()
    out = codec(levels)
    ref = codec.decode(codec.encode(levels), SHAPES)
    assert [tuple(o.shape) for o in out] == [tuple(lv.shape) for lv in levels]
    assert all(torch.equal(a, b) for a, b in zip(out, ref))
    codec.train()
    train_out = codec(levels)  # the straight-through path gives the same numbers forward
    assert all(torch.allclose(a, b, atol=1e-5) for a, b in zip(train_out, out))


def test_without_bottleneck_int8_stays_within_the_bound():
    codec = MessageCodec(MessageConfig(quantisation=Quantisation.INT8), 8, 4).eval()
    levels = _levels()
    for lv, out in zip(levels, codec(levels)):
        bound = lv[0].abs().amax(dim=(1, 2)) / 127 / 2
        assert torch.all((out - lv)[0].abs().amax(dim=(1, 2)) <= bound + 1e-6)


def test_unsent_levels_are_rebuilt_from_the_nearest_sent_one():
    codec = MessageCodec(MessageConfig(levels=(1,)), 8, 4).eval()
    levels = _levels()
    out = codec(levels)
    assert torch.equal(out[1], levels[1])
    assert torch.allclose(out[2], torch.nn.functional.avg_pool2d(levels[1], 2), atol=1e-6)
    assert out[0].shape == levels[0].shape and out[3].shape == levels[3].shape
    assert [c.level for c in codec.encode(levels)] == [1]


def test_gradients_reach_bottleneck_and_confidence():
    codec = MessageCodec(MessageConfig(bottleneck_channels=3, quantisation=Quantisation.INT8,
                                       sparsity_threshold=0.5), 8, 4).train()
    levels = [lv.requires_grad_(True) for lv in _levels()]
    sum(o.square().sum() for o in codec(levels)).backward()
    b = codec.bottleneck
    assert all(m.weight.grad is not None and m.weight.grad.abs().sum() > 0 for m in b.encoders)
    assert all(m.weight.grad.abs().sum() > 0 for m in b.confidence)
    assert len(codec.rate_terms) == 4 and codec.rate() is not None
    codec.start_clip()
    assert codec.rate() is None


def test_pca_start_reconstructs_a_low_rank_signal():
    codec = MessageCodec(MessageConfig(bottleneck_channels=2), 8, 1).eval()
    g = torch.Generator().manual_seed(3)
    basis, mean = torch.randn(8, 2, generator=g), torch.randn(8, generator=g)
    samples = torch.randn(500, 2, generator=g) @ basis.T + mean
    assert codec.bottleneck.fit_pca(0, samples) == pytest.approx(1.0, abs=1e-6)
    x = samples[:64].T.reshape(1, 8, 8, 8)
    assert torch.allclose(codec([x])[0], x, atol=1e-4)


def test_codec_id_follows_weights_and_settings():
    a = MessageCodec(MessageConfig(bottleneck_channels=2), 8, 4)
    b = MessageCodec(MessageConfig(bottleneck_channels=2), 8, 4)
    b.load_state_dict(a.state_dict())
    assert a.codec_id() == b.codec_id() and len(a.codec_id()) == 8
    with torch.no_grad():
        b.bottleneck.encoders[0].bias.add_(1.0)
    assert a.codec_id() != b.codec_id()


def test_config_defaults_off_and_checks():
    assert not tiny().message.enabled and describe(MessageConfig()) == "none"
    assert message_preset("k8").bottleneck_channels == 8 and describe(message_preset("k8")) == "k8"
    with pytest.raises(ConfigError, match="unknown message preset"):
        message_preset("k7")
    for bad, match in [(dict(levels=(4,)), "levels"), (dict(levels=(0, 0)), "levels"),
                       (dict(bottleneck_channels=33), "bottleneck_channels"),
                       (dict(sparsity_threshold=0.5), "needs model.message.bottleneck_channels"),
                       (dict(bottleneck_channels=2, sparsity_threshold=1.0), "sparsity_threshold"),
                       (dict(zstd_level=23), "zstd_level")]:
        with pytest.raises(ConfigError, match=match):
            replace(tiny(), message=MessageConfig(**bad))
