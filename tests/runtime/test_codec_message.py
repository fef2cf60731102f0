"""Version-2 messages (a codec's coded maps): the round trip against the model's own round trip, exact byte
accounting, the zero-cell message of an empty scene, determinism, and every malformed kind refused by name."""

import struct

import numpy as np
import pytest
import torch
import zstandard

from letvic.models.codec import MessageCodec
from letvic.models.codec_config import MessageConfig, Quantisation
from letvic.runtime import codec_payload
from letvic.runtime.guard import MessageGuard
from letvic.runtime.keys import SIGNATURE_BYTES, SigningKey
from letvic.runtime.message import (_FIXED2, _LEVEL2, CODEC_VERSION, FeatureDtype, MessageRejected, Rejection,
                                    encode, parse)
from letvic.runtime.split import RoadsideFeatures

MODEL = b"M" * 8
C = 6
SHAPES = ((8, 8), (4, 4), (2, 2))
BIG = 1 << 20
KEY = SigningKey.generate()


def features(seed=0, scale=3.0):
    g = torch.Generator().manual_seed(seed)
    T = np.eye(4)
    T[:3, 3] = [120.0, 40.0, 6.0]
    return RoadsideFeatures([torch.randn(1, C, h, w, generator=g) * scale for h, w in SHAPES], 1626155123.8,
                            T, "0010", "000501")


def codec(**kw) -> MessageCodec:
    torch.manual_seed(0)
    m = MessageCodec(MessageConfig(**kw), C, len(SHAPES)).eval()
    if m.bottleneck is not None:
        torch.nn.init.normal_(m.bottleneck.confidence[0].weight, std=1.0)
    return m


def message(c: MessageCodec, f=None, seq=5) -> bytes:
    return encode(f or features(), KEY, seq, MODEL, sent_ns=1000, codec=c)


SETTINGS = [dict(quantisation=Quantisation.INT8), dict(quantisation=Quantisation.FLOAT16, zstd_level=0),
            dict(bottleneck_channels=2, quantisation=Quantisation.INT8, sparsity_threshold=0.5, levels=(0, 2)),
            dict(bottleneck_channels=3)]


@pytest.mark.parametrize("kw", SETTINGS)
def test_round_trip_equals_the_models_round_trip(kw):
    c, f = codec(**kw), features()
    m = parse(message(c, f), BIG)
    h = m.header
    assert h.version == CODEC_VERSION and h.codec_id == c.codec_id() and h.level_shapes == SHAPES
    assert h.channels == c.code_channels and h.sent_levels == c.sent and h.quantisation is c.cfg.quantisation
    assert KEY.trusted().verifies(m.signature, m.signed)
    back = m.features(codec=c)
    for a, b in zip(c(f.levels), back.levels):
        assert torch.equal(a, b)
    assert back.frame_id == "000501" and back.capture_time_s == f.capture_time_s


def test_byte_accounting_is_exact():
    c = codec(quantisation=Quantisation.INT8, zstd_level=0)
    data = message(c)
    cells = sum(h * w for h, w in SHAPES)
    payload = len(SHAPES) * C * 4 + C * cells  # per-level float32 scales + one int8 per value
    assert len(data) == _FIXED2.size + len(SHAPES) * _LEVEL2.size + payload + SIGNATURE_BYTES
    assert _FIXED2.size == 4 + 2 + 1 + 1 + 8 + 8 + 8 + 8 + 8 + 8 + 16 * 8 + 64 + 64 + 2 + 1 + 1 + 4 + 4
    z = codec(quantisation=Quantisation.INT8)  # zstd: the header announces the compressed length
    m = parse(message(z), BIG)
    assert m.header.raw_payload_bytes == payload
    assert len(message(z)) == _FIXED2.size + len(SHAPES) * _LEVEL2.size + m.header.payload_bytes + SIGNATURE_BYTES


def test_empty_scene_sends_zero_cells():
    c = codec(bottleneck_channels=2, quantisation=Quantisation.INT8, sparsity_threshold=0.5)
    with torch.no_grad():
        for head in c.bottleneck.confidence:
            head.weight.zero_()
            head.bias.fill_(-10.0)  # no cell is confident
    m = parse(message(c, features(scale=0.0)), BIG)
    assert all(item.mask is not None and int(item.mask.sum()) == 0 for item in m.coded)
    assert all(item.quantised.values.shape == (2, 0) for item in m.coded)
    assert m.header.raw_payload_bytes == sum(codec_payload.mask_bytes(s) + 2 * 4 for s in SHAPES)
    back = m.features(codec=c).levels
    for i, lv in enumerate(back):  # a zero code decodes to the decoder's bias everywhere
        bias = c.bottleneck.decoders[i].bias
        assert torch.allclose(lv[0], bias[:, None, None].expand_as(lv[0]))


def test_encoded_bytes_are_deterministic():
    c = codec(bottleneck_channels=2, quantisation=Quantisation.INT8, sparsity_threshold=0.5)
    assert message(c) == message(c)
    assert message(c) != message(c, features(seed=1))


def test_version_1_still_reads_and_a_codec_message_needs_the_codec():
    v1 = parse(encode(features(), KEY, 1, MODEL, FeatureDtype.FLOAT16, sent_ns=10), BIG)
    assert v1.header.version == 1 and len(v1.features().levels) == 3
    c = codec(bottleneck_channels=2)
    m = parse(message(c), BIG)
    with pytest.raises(MessageRejected) as info:
        m.features()
    assert info.value.reason is Rejection.INCOMPATIBLE
    other = codec(bottleneck_channels=2)
    with torch.no_grad():
        other.bottleneck.decoders[0].bias.add_(1)
    with pytest.raises(MessageRejected, match="codec id"):
        m.features(codec=other)
    with pytest.raises(ValueError, match="version-2"):
        m.levels()
    same_id = codec(bottleneck_channels=2, levels=(0, 1))  # a trusted sender's layout the codec does not have
    same_id.codec_id = c.codec_id
    with pytest.raises(MessageRejected, match="code channels") as info:
        m.features(codec=same_id)
    assert info.value.reason is Rejection.INCOMPATIBLE


def test_guard_refuses_another_codec():
    c = codec(quantisation=Quantisation.INT8)
    shapes = [(C, h, w) for h, w in SHAPES]
    data = encode(features(), KEY, 9, MODEL, sent_ns=10**18, codec=c)
    assert MessageGuard([KEY.trusted()], MODEL, shapes, codec_id=c.codec_id()).check(data, 10**18) is not None
    with pytest.raises(MessageRejected) as info:
        MessageGuard([KEY.trusted()], MODEL, shapes).check(data, 10**18)
    assert info.value.reason is Rejection.INCOMPATIBLE


def _resign(signed: bytes) -> bytes:
    return signed + KEY.sign(signed)


def _patch(data: bytes, offset: int, fmt: str, value) -> bytes:
    signed = bytearray(data[:-SIGNATURE_BYTES])
    struct.pack_into(fmt, signed, offset, value)
    return _resign(bytes(signed))


_OFF = {name: struct.calcsize("<4sHBB8s8s8sQqd16d64s64s" + tail) for name, tail in
        [("channels", ""), ("flags", "H"), ("num_sent", "HB"), ("raw", "HBB"), ("payload", "HBBI")]}


def _malformed_cases():
    c = codec(quantisation=Quantisation.INT8)
    good = message(c)
    head = _FIXED2.size + len(SHAPES) * _LEVEL2.size
    raw = parse(good, BIG).header.raw_payload_bytes
    cases = {
        "truncated": good[:-10],
        "truncated inside the level table": good[:_FIXED2.size + 2],
        "trailing bytes": good + b"\0",
        "bad version": _patch(good, 4, "<H", 3),
        "bad quantisation": _patch(good, 6, "<B", 9),
        "no levels": _patch(good, 7, "<B", 0),
        "zero code channels": _patch(good, _OFF["channels"], "<H", 0),
        "unknown flag": _patch(good, _OFF["flags"], "<B", 0x80),
        "sent count": _patch(good, _OFF["num_sent"], "<B", 1),
        "raw length over the shapes' bound": _patch(good, _OFF["raw"], "<I", 10**6),
        "raw length differs": _patch(good, _OFF["raw"], "<I", raw - 1),
        "zero side": _patch(good, _FIXED2.size, "<H", 0),
        "bad sent flag": _patch(good, _FIXED2.size + 4, "<B", 2),
        "corrupt zstd": _resign(good[:head] + bytes(len(good) - head - SIGNATURE_BYTES)),
        "bad magic": _patch(good, 0, "<4s", b"XXXX"),
    }
    # a payload that decompresses fine but holds a NaN scale / a NaN float16 value
    f16 = codec(quantisation=Quantisation.FLOAT16, zstd_level=0)
    nan = features()
    nan.levels[1][0, 0, 0, 0] = float("nan")
    cases["NaN value"] = encode(nan, KEY, 5, MODEL, sent_ns=1000, codec=f16, check_finite=False)
    i8 = codec(quantisation=Quantisation.INT8, zstd_level=0)
    plain = bytearray(message(i8)[:-SIGNATURE_BYTES])
    struct.pack_into("<f", plain, head, float("nan"))  # the first level's first scale
    cases["NaN scale"] = _resign(bytes(plain))
    sparse = codec(bottleneck_channels=2, quantisation=Quantisation.INT8, sparsity_threshold=0.5, zstd_level=0)
    cases["bad shapes for the payload"] = _patch(message(sparse), _FIXED2.size, "<H", 7)
    plain = bytearray(message(sparse)[:-SIGNATURE_BYTES])
    plain[head + codec_payload.mask_bytes(SHAPES[0]) - 1] ^= 0x80  # one cell more or less than the values
    cases["mask bit on a cell the payload lacks"] = _resign(bytes(plain))
    tail = bytearray(message(codec(bottleneck_channels=2, quantisation=Quantisation.INT8, sparsity_threshold=0.5,
                                   zstd_level=0, levels=(2,)))[:-SIGNATURE_BYTES])
    tail[head] |= 0x10  # the 2 x 2 level's mask byte: bit 4 is past its 4 cells
    cases["mask bits past the last cell"] = _resign(bytes(tail))
    return cases


@pytest.mark.parametrize("name", list(_malformed_cases()))
def test_every_malformed_kind_is_refused_by_name(name):
    data = _malformed_cases()[name]
    with pytest.raises(MessageRejected) as info:
        parse(data, BIG)
    assert info.value.reason is Rejection.MALFORMED, info.value.detail


def test_oversized_is_refused_before_parsing():
    data = message(codec(quantisation=Quantisation.INT8))
    with pytest.raises(MessageRejected) as info:
        parse(data, len(data) - 1)
    assert info.value.reason is Rejection.OVERSIZED


def test_a_decompression_bomb_is_refused():
    c = codec(quantisation=Quantisation.INT8)
    good = message(c)
    head = _FIXED2.size + len(SHAPES) * _LEVEL2.size
    bomb = zstandard.ZstdCompressor().compress(bytes(10**7))
    signed = bytearray(good[:head])
    struct.pack_into("<I", signed, _OFF["payload"], len(bomb))
    with pytest.raises(MessageRejected, match="zstandard|decompresses"):
        parse(_resign(bytes(signed) + bomb), BIG)
