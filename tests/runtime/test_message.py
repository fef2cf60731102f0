"""The message layout round-trips, and the strict parser refuses every malformed field (counted reasons are in
test_guard.py)."""

import struct
import time

import numpy as np
import pytest
import torch

from letvic.runtime.keys import SIGNATURE_BYTES, SigningKey
from letvic.runtime.message import (MIN_BYTES, FeatureDtype, MessageRejected, Rejection, SequenceCounter, encode,
                                    model_id, parse)
from letvic.runtime.split import RoadsideFeatures

MODEL = b"M" * 8


def features(channels=4, shapes=((8, 8), (4, 4)), seed=0):
    g = torch.Generator().manual_seed(seed)
    T = np.eye(4)
    T[:3, 3] = [120.0, 40.0, 6.0]
    return RoadsideFeatures([torch.randn(1, channels, h, w, generator=g) * 3 for h, w in shapes], 1626155123.841356,
                            T, "0010", "000501")


@pytest.mark.parametrize("dtype,atol", [(FeatureDtype.FLOAT32, 0.0), (FeatureDtype.FLOAT16, 1e-2)])
def test_a_message_round_trips(dtype, atol):
    key = SigningKey.generate()
    f = features()
    data = encode(f, key, 7, MODEL, dtype, sent_ns=123)
    m = parse(data, max_bytes=1 << 20)
    h = m.header
    assert (h.sequence_number, h.sent_ns, h.capture_time_s, h.sequence_id, h.frame_id) == (7, 123, f.capture_time_s,
                                                                                           "0010", "000501")
    assert h.key_id == key.key_id and h.model_id == MODEL and h.dtype is dtype
    assert h.level_shapes == ((8, 8), (4, 4)) and h.channels == 4
    np.testing.assert_array_equal(h.T_world_from_inf, f.T_world_from_inf)
    assert key.trusted().verifies(m.signature, m.signed)
    back = m.features()
    for a, b in zip(f.levels, back.levels):
        assert b.shape == a.shape
        torch.testing.assert_close(b.float(), a, rtol=1e-3 if atol else 0, atol=atol)
    assert len(data) == MIN_BYTES - 4 + 2 * 4 + 4 * (64 + 16) * np.dtype(dtype.numpy).itemsize


def test_float16_clamps_instead_of_sending_infinity():
    f = features()
    f.levels[0][0, 0, 0, 0] = 1e6
    m = parse(encode(f, SigningKey.generate(), 1, MODEL), 1 << 20)
    assert np.isfinite(m.levels()[0]).all() and float(m.levels()[0][0, 0, 0]) == 65504.0


def test_maps_with_a_nan_are_not_sent():
    f = features()
    f.levels[0][0, 1, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        encode(f, SigningKey.generate(), 1, MODEL)


def _resigned(data: bytes, offset: int, value: bytes, key: SigningKey) -> bytes:
    """``data`` with bytes at ``offset`` replaced and signed again (a well-signed malformed message)."""
    signed = bytearray(data[:-SIGNATURE_BYTES])
    signed[offset:offset + len(value)] = value
    return bytes(signed) + key.sign(bytes(signed))


@pytest.mark.parametrize("offset,value,match", [
    (0, b"XXXX", "magic"),
    (4, struct.pack("<H", 3), "version"),
    (6, b"\x07", "dtype"),
    (7, b"\x00", "levels"),
    (7, b"\x09", "levels"),
    (7, b"\x03", "level shapes|payload length"),
    (32, struct.pack("<q", 0), "sent time"),
    (40, struct.pack("<d", float("nan")), "capture time"),
    (48, struct.pack("<d", float("inf")), "not finite"),
    (48, struct.pack("<d", 2.0), "rigid"),
    (48 + 12 * 8, struct.pack("<d", 0.5), "rigid"),
    (176, b"\x01", "sequence id"),
    (240, b"\n", "frame id"),
    (304, struct.pack("<H", 0), "channels"),
    (304, struct.pack("<H", 5), "payload length"),
    (306, struct.pack("<H", 1), "reserved"),
    (308, struct.pack("<I", 1), "payload length"),
    (312, struct.pack("<H", 0), "level shapes"),
    (312, struct.pack("<H", 9), "payload length"),
])
def test_every_field_is_checked(offset, value, match):
    key = SigningKey.generate()
    data = _resigned(encode(features(), key, 1, MODEL), offset, value, key)
    with pytest.raises(MessageRejected, match=match) as info:
        parse(data, 1 << 20)
    assert info.value.reason is Rejection.MALFORMED


def test_truncated_extended_and_oversized_messages_are_refused():
    data = encode(features(), SigningKey.generate(), 1, MODEL)
    for bad in (data[:-1], data[:100], data[:MIN_BYTES - 1], b"", data + b"\0"):
        with pytest.raises(MessageRejected) as info:
            parse(bad, 1 << 20)
        assert info.value.reason is Rejection.MALFORMED
    with pytest.raises(MessageRejected) as info:
        parse(data, len(data) - 1)
    assert info.value.reason is Rejection.OVERSIZED


def test_v2x_sim_tokens_fit_in_the_id_fields():
    f = features()
    f.sequence_id, f.frame_id = "scene_1", "8ccd023bdd102c56c1d6db0d55f42a08"
    h = parse(encode(f, SigningKey.generate(), 1, MODEL), 1 << 20).header
    assert (h.sequence_id, h.frame_id) == ("scene_1", "8ccd023bdd102c56c1d6db0d55f42a08")


def test_ids_that_do_not_fit_are_refused_when_encoding():
    f = features()
    f.sequence_id = "x" * 65
    with pytest.raises(ValueError, match="sequence id"):
        encode(f, SigningKey.generate(), 1, MODEL)


def test_sequence_numbers_increase_and_start_above_an_earlier_run():
    a = SequenceCounter()
    first = [a.next() for _ in range(100)]
    assert all(y > x for x, y in zip(first, first[1:]))
    time.sleep(0.01)  # a restart takes longer than the 100 numbers took (at most one per microsecond is ahead)
    assert SequenceCounter().next() > first[-1]


def test_the_model_id_follows_the_roadside_weights(tiny_model):
    a = model_id(tiny_model)
    assert model_id(tiny_model) == a and len(a) == 8
    with torch.no_grad():
        tiny_model.decoder.parameters().__next__().add_(1.0)  # the vehicle half: not in the id
    assert model_id(tiny_model) == a
    with torch.no_grad():
        tiny_model.trunk.parameters().__next__().add_(1.0)
    assert model_id(tiny_model) != a
