"""The roadside message: a versioned binary layout, signed with Ed25519, and its strict parser.

Layout (little-endian), version 1::

    header   magic "LVIC" (4 B) | version u16 | dtype u8 (1 float16, 2 float32) | levels L u8
             | key id (8 B) | model id (8 B) | sequence number u64 | sent time i64 (ns, sender's wall clock)
             | capture time f64 (s, the sensors' clock) | T_world_from_inf 16 x f64 (row-major)
             | sequence id (64 B, ASCII, NUL-padded) | frame id (64 B, same) | channels C u16
             | reserved u16 (0) | payload bytes u32
             | L x (rows u16, cols u16)
    payload  the L feature maps (C, rows, cols) of ``dtype``, C-ordered, one after the other
    signature 64 B, Ed25519 over header + payload

Version 2 carries the coded maps of the model's message codec (``model.message``,
:class:`~letvic.models.codec.MessageCodec`)::

    header   magic "LVIC" (4 B) | version u16 (2) | quantisation u8 (1 float16, 2 float32, 3 int8)
             | levels L u8 (the model's FPN levels) | key id (8 B) | model id (8 B) | codec id (8 B)
             | sequence number u64 | sent time i64 | capture time f64 | T_world_from_inf 16 x f64
             | sequence id (64 B) | frame id (64 B) | code channels k u16 | flags u8 (bit 0: zstandard,
             bit 1: sparse; the others 0) | sent levels S u8 | raw payload bytes u32 | payload bytes u32
             | L x (rows u16, cols u16, sent u8 (0 / 1), reserved u8 (0))
    payload  the raw payload of :mod:`letvic.runtime.codec_payload` (per sent level: cell mask when sparse,
             int8 scales, values), one zstandard frame of it when the flag says so
    signature 64 B, Ed25519 over header + payload

Version 1 messages stay readable (a vehicle without a codec reads them as before); a version-2 message
needs the vehicle's model to carry the same codec (its codec id), else it is INCOMPATIBLE. The size of a
message, wherever one is reported, is ``len()`` of these bytes.

:func:`parse` checks every field (magic, version, dtype, level count and sizes, channel count, ids,
finite rigid pose, reserved zero, payload length against the shapes, total length exact) and refuses
with :class:`MessageRejected` and a :class:`Rejection` reason; the signature, the sender's key, the
time window and replays are checked by :mod:`letvic.runtime.guard`, which counts every reason.
float16 maps are clamped to +-65504 before encoding; :func:`encode` refuses maps holding a NaN.
"""

from __future__ import annotations

import enum
import math
import struct
import time
from dataclasses import dataclass

import numpy as np
import torch

from letvic.models.codec import CODEC_ID_BYTES, CodedLevel, MessageCodec
from letvic.models.codec_config import Quantisation
from letvic.runtime import codec_payload
from letvic.runtime.keys import KEY_ID_BYTES, SIGNATURE_BYTES, SigningKey
from letvic.runtime.split import RoadsideFeatures

MAGIC = b"LVIC"
VERSION = 1
#: the codec format (version 2); :data:`VERSIONS`: what this reader knows
CODEC_VERSION = 2
VERSIONS = (VERSION, CODEC_VERSION)
#: bytes of each id field (sequence id, frame id): SPD's are 4 and 6 digits, V2X-Sim's 32-character tokens
ID_BYTES = 64
#: model-id bytes: a digest of the roadside half's weights (:func:`model_id`)
MODEL_ID_BYTES = 8
#: bounds the parser enforces before looking at the payload
MAX_LEVELS = 8
MAX_CHANNELS = 4096
MAX_SIDE = 4096
#: a rigid pose's rotation must be orthonormal to this (and its last row 0 0 0 1)
POSE_TOLERANCE = 1e-3

_FIXED = struct.Struct(f"<4sHBB{KEY_ID_BYTES}s{MODEL_ID_BYTES}sQqd16d{ID_BYTES}s{ID_BYTES}sHHI")
_LEVEL = struct.Struct("<HH")
_FIXED2 = struct.Struct(f"<4sHBB{KEY_ID_BYTES}s{MODEL_ID_BYTES}s{CODEC_ID_BYTES}sQqd16d{ID_BYTES}s{ID_BYTES}sHBBII")
_LEVEL2 = struct.Struct("<HHBB")
FLAG_ZSTD, FLAG_SPARSE = 1, 2
#: the smallest possible message (one level, no payload)
MIN_BYTES = _FIXED.size + _LEVEL.size + SIGNATURE_BYTES


class FeatureDtype(enum.IntEnum):
    """The number type of the payload."""

    FLOAT16 = 1
    FLOAT32 = 2

    @property
    def numpy(self) -> np.dtype:
        return np.dtype("<f2") if self is FeatureDtype.FLOAT16 else np.dtype("<f4")

    @classmethod
    def parse(cls, name: str) -> FeatureDtype:
        try:
            return cls[name.upper()]
        except KeyError:
            raise ValueError(f"expected float16 or float32, got {name!r}") from None


class Rejection(enum.Enum):
    """Why the vehicle refused a message (each counted)."""

    FORGED = "forged"  # unknown key, or a signature that does not verify
    REPLAYED = "replayed"  # a sequence number already accepted, or older than the replay memory
    STALE = "stale"  # sent outside the time window around the receiver's clock
    MALFORMED = "malformed"  # any field out of its layout or range, truncated, trailing bytes
    OVERSIZED = "oversized"  # longer than the size bound
    INCOMPATIBLE = "incompatible"  # a roadside half other than the vehicle's model (model id or shapes)


class MessageRejected(Exception):
    """A message refused, with its :class:`Rejection` reason and a one-line detail."""

    def __init__(self, reason: Rejection, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class MessageHeader:
    """The parsed header of a message (see the module docstring for the layout).

    Attributes:
        version: layout version. dtype: payload number type. key_id: the signer's key id (8 B).
        model_id: digest of the sender's roadside half (8 B). sequence_number: the sender's counter.
        sent_ns: sender's wall clock (Unix ns) when signed. capture_time_s: the sweep's timestamp (s).
        T_world_from_inf: (4, 4) float64 pose of the infrastructure LiDAR.
        sequence_id, frame_id: the infrastructure sweep's ids. channels: C.
        level_shapes: L (rows, cols).
        Version 2 only: codec_id (8 B), quantisation, compressed (zstandard), sparse, sent_levels (the level
        indices sent), raw_payload_bytes; there ``channels`` is the code channels k and ``dtype`` is None.
    """

    version: int
    dtype: FeatureDtype
    key_id: bytes
    model_id: bytes
    sequence_number: int
    sent_ns: int
    capture_time_s: float
    T_world_from_inf: np.ndarray
    sequence_id: str
    frame_id: str
    channels: int
    level_shapes: tuple[tuple[int, int], ...]
    codec_id: bytes = b""
    quantisation: Quantisation | None = None
    compressed: bool = False
    sparse: bool = False
    sent_levels: tuple[int, ...] = ()
    raw_payload_bytes: int = 0
    payload_length: int = -1

    @property
    def payload_bytes(self) -> int:
        if self.version == CODEC_VERSION:
            return self.payload_length
        return self.channels * sum(h * w for h, w in self.level_shapes) * self.dtype.numpy.itemsize


@dataclass(frozen=True)
class Message:
    """A parsed message: its header, the bytes the signature covers, the signature."""

    header: MessageHeader
    signed: bytes
    signature: bytes
    coded: list[CodedLevel] | None = None  # version 2: the parsed payload

    @property
    def payload(self) -> memoryview:
        return memoryview(self.signed)[len(self.signed) - self.header.payload_bytes:]

    def levels(self) -> list[np.ndarray]:
        """The L maps (C, rows, cols) of a version-1 payload (read-only views)."""
        if self.header.version != VERSION:
            raise ValueError("a version-2 message carries codes: decode them with features(codec=...)")
        out, offset, dt, c = [], 0, self.header.dtype.numpy, self.header.channels
        payload = self.payload
        for h, w in self.header.level_shapes:
            n = c * h * w
            out.append(np.frombuffer(payload, dtype=dt, count=n, offset=offset).reshape(c, h, w))
            offset += n * dt.itemsize
        return out

    def features(self, device: torch.device | str = "cpu", codec: MessageCodec | None = None) -> RoadsideFeatures:
        """The :class:`RoadsideFeatures` for the vehicle half (maps as (1, C, rows, cols) tensors); a
        version-2 message is decoded by ``codec``, which must be the sender's (its codec id), else
        :class:`MessageRejected` INCOMPATIBLE."""
        h = self.header
        if h.version == CODEC_VERSION:
            if codec is None or codec.codec_id() != h.codec_id:
                raise MessageRejected(Rejection.INCOMPATIBLE, f"codec id {h.codec_id.hex()}, this vehicle's model "
                                      f"has {'no codec' if codec is None else codec.codec_id().hex()}")
            if (h.sent_levels, h.channels, len(h.level_shapes)) != (codec.sent, codec.code_channels, codec.num_levels):
                raise MessageRejected(Rejection.INCOMPATIBLE, f"levels {h.sent_levels} of {len(h.level_shapes)} with "
                                      f"{h.channels} code channels; the codec sends {codec.sent} of "
                                      f"{codec.num_levels} with {codec.code_channels}")
            levels = codec.decode(self.coded, list(h.level_shapes), device)
        else:
            levels = [torch.from_numpy(lv.astype(lv.dtype.newbyteorder("="), copy=True))[None].to(device)
                      for lv in self.levels()]
        return RoadsideFeatures(levels, h.capture_time_s, h.T_world_from_inf.copy(), h.sequence_id, h.frame_id)


def model_id(model: torch.nn.Module) -> bytes:
    """An 8-byte digest of the roadside half's weights (``infrastructure_pillars.*`` and ``trunk.*``): two
    processes that loaded the same checkpoint agree on it; the vehicle refuses another model's features."""
    import hashlib

    digest = hashlib.sha256()
    for name, tensor in sorted(model.state_dict().items()):
        if name.startswith(("infrastructure_pillars.", "trunk.")):
            digest.update(name.encode())
            digest.update(tensor.detach().to("cpu").contiguous().numpy().tobytes())
    return digest.digest()[:MODEL_ID_BYTES]


class SequenceCounter:
    """A sender's sequence numbers: strictly increasing, and above every number an earlier run of the same
    unit sent (each is at least the wall clock in microseconds), so a restarted roadside is not taken for a
    replay."""

    def __init__(self) -> None:
        self.last = 0

    def next(self) -> int:
        self.last = max(self.last + 1, time.time_ns() // 1000)
        return self.last


def _id_field(text: str, what: str) -> bytes:
    raw = text.encode("ascii")
    if len(raw) > ID_BYTES or b"\0" in raw:
        raise ValueError(f"{what} {text!r}: expected at most {ID_BYTES} ASCII characters")
    return raw.ljust(ID_BYTES, b"\0")


def encode(features: RoadsideFeatures, key: SigningKey, sequence_number: int, model: bytes,
           dtype: FeatureDtype = FeatureDtype.FLOAT16, sent_ns: int | None = None, check_finite: bool = True,
           codec: MessageCodec | None = None) -> bytes:
    """The signed message of ``features`` (version 1; version 2 when ``codec`` is given).

    Args:
        features: the roadside half's output (L maps (1, C, rows, cols), same C).
        key: the roadside unit's signing key.
        sequence_number: from the sender's :class:`SequenceCounter`.
        model: :func:`model_id` of the sender's model.
        dtype: payload number type (float16 halves the bytes; float32 is exact).
        sent_ns: the sender's wall clock in ns (default: now).
        check_finite: refuse (ValueError) maps with a non-finite value after the float16 clamp (tests turn it
            off to make the message a vehicle must refuse).
        codec: the sender's model's codec (``model.message``): the maps are coded by it and sent as version 2
            (``dtype`` is then unused).
    """
    sent_ns = time.time_ns() if sent_ns is None else int(sent_ns)
    if codec is not None:
        return _encode_codec(features, key, sequence_number, model, codec, sent_ns, check_finite)
    levels = [lv.detach().float()[0] for lv in features.levels]
    if not 1 <= len(levels) <= MAX_LEVELS or len({lv.shape[0] for lv in levels}) != 1:
        raise ValueError(f"expected 1..{MAX_LEVELS} maps (1, C, H, W) of one C, got "
                         f"{[tuple(lv.shape) for lv in levels]}")
    if dtype is FeatureDtype.FLOAT16:
        levels = [lv.clamp(-65504.0, 65504.0) for lv in levels]
    arrays = [lv.cpu().numpy().astype(dtype.numpy) for lv in levels]
    if check_finite and not all(np.isfinite(a).all() for a in arrays):
        raise ValueError("the feature maps hold a non-finite value; not sent")
    T = np.asarray(features.T_world_from_inf, dtype=np.float64).reshape(4, 4)
    header = _FIXED.pack(MAGIC, VERSION, int(dtype), len(arrays), key.key_id, model, sequence_number,
                         sent_ns, float(features.capture_time_s),
                         *T.reshape(-1).tolist(), _id_field(features.sequence_id, "sequence id"),
                         _id_field(features.frame_id, "frame id"), arrays[0].shape[0], 0,
                         sum(a.nbytes for a in arrays))
    header += b"".join(_LEVEL.pack(a.shape[1], a.shape[2]) for a in arrays)
    signed = header + b"".join(a.tobytes() for a in arrays)
    return signed + key.sign(signed)


def _encode_codec(features: RoadsideFeatures, key: SigningKey, sequence_number: int, model: bytes,
                  codec: MessageCodec, sent_ns: int, check_finite: bool) -> bytes:
    """Version 2: ``features``' maps coded by ``codec``, its payload compressed by its zstandard level."""
    levels = [lv.detach().float() for lv in features.levels]
    if len(levels) != codec.num_levels or not 1 <= len(levels) <= MAX_LEVELS:
        raise ValueError(f"expected the codec's {codec.num_levels} maps, got {len(levels)}")
    if check_finite and not all(torch.isfinite(lv).all() for lv in levels):
        raise ValueError("the feature maps hold a non-finite value; not sent")
    coded = codec.encode(levels)
    cfg = codec.cfg
    sparse = cfg.sparsity_threshold > 0 and codec.bottleneck is not None
    raw = codec_payload.pack(coded, cfg.quantisation, sparse)
    payload = codec_payload.compress(raw, cfg.zstd_level)
    flags = (FLAG_ZSTD if cfg.zstd_level > 0 else 0) | (FLAG_SPARSE if sparse else 0)
    T = np.asarray(features.T_world_from_inf, dtype=np.float64).reshape(4, 4)
    header = _FIXED2.pack(MAGIC, CODEC_VERSION, codec_payload.QUANTISATION_CODES[cfg.quantisation], len(levels),
                          key.key_id, model, codec.codec_id(), sequence_number, sent_ns,
                          float(features.capture_time_s), *T.reshape(-1).tolist(),
                          _id_field(features.sequence_id, "sequence id"), _id_field(features.frame_id, "frame id"),
                          codec.code_channels, flags, len(coded), len(raw), len(payload))
    header += b"".join(_LEVEL2.pack(int(lv.shape[-2]), int(lv.shape[-1]), int(i in codec.sent), 0)
                       for i, lv in enumerate(levels))
    signed = header + payload
    return signed + key.sign(signed)


def _malformed(detail: str) -> MessageRejected:
    return MessageRejected(Rejection.MALFORMED, detail)


def _id_text(raw: bytes, what: str) -> str:
    text = raw.rstrip(b"\0")
    if b"\0" in text or not all(0x21 <= b < 0x7F for b in text):
        raise _malformed(f"{what} is not printable ASCII")
    return text.decode("ascii")


def _check_counts(num_levels: int, channels: int, channels_name: str) -> None:
    """The level and channel counts of a header (either version) within the parser's bounds."""
    if not 1 <= num_levels <= MAX_LEVELS:
        raise _malformed(f"{num_levels} levels, expected 1..{MAX_LEVELS}")
    if not 1 <= channels <= MAX_CHANNELS:
        raise _malformed(f"{channels} {channels_name}, expected 1..{MAX_CHANNELS}")


def _checked_times_and_pose(sent_ns: int, capture: float, T) -> np.ndarray:
    """(4, 4) float64 ``T_world_from_inf`` from a header's 16 row-major values, after its sent time (> 0 ns),
    capture time (finite) and the pose (rigid) are checked."""
    if sent_ns <= 0:
        raise _malformed(f"sent time {sent_ns} ns")
    if not math.isfinite(capture):
        raise _malformed("capture time is not finite")
    pose = np.array(T, dtype=np.float64).reshape(4, 4)
    _check_pose(pose)
    return pose


def _check_pose(T: np.ndarray) -> None:
    if not np.isfinite(T).all():
        raise _malformed("T_world_from_inf is not finite")
    R = T[:3, :3]
    with np.errstate(all="ignore"):  # a huge entry overflows to inf: refused below
        orthonormal = (np.abs(R @ R.T - np.eye(3)).max() <= POSE_TOLERANCE
                       and abs(np.linalg.det(R) - 1.0) <= POSE_TOLERANCE)
    if np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]).max() > 1e-9 or not orthonormal:
        raise _malformed("T_world_from_inf is not a rigid transform")


def parse(data: bytes | bytearray | memoryview, max_bytes: int) -> Message:
    """The message in ``data``, every field checked (the signature is not verified here).

    Raises:
        MessageRejected: OVERSIZED (longer than ``max_bytes``) or MALFORMED (with the field at fault).
    """
    n = len(data)
    if n > max_bytes:
        raise MessageRejected(Rejection.OVERSIZED, f"{n} bytes, the bound is {max_bytes}")
    if n < MIN_BYTES:
        raise _malformed(f"{n} bytes, shorter than the smallest message ({MIN_BYTES})")
    data = bytes(data)
    magic, version = struct.unpack_from("<4sH", data)
    if magic != MAGIC:
        raise _malformed(f"magic {magic!r}, expected {MAGIC!r}")
    if version not in VERSIONS:
        raise _malformed(f"version {version}, this reader knows {list(VERSIONS)}")
    if version == CODEC_VERSION:
        return _parse_codec(data)
    (magic, version, dtype, num_levels, key, model, seq, sent_ns, capture, *rest) = _FIXED.unpack_from(data)
    T, (seq_id, frame_id, channels, reserved, payload_bytes) = rest[:16], rest[16:]
    if dtype not in (FeatureDtype.FLOAT16, FeatureDtype.FLOAT32):
        raise _malformed(f"dtype {dtype}, expected 1 (float16) or 2 (float32)")
    _check_counts(num_levels, channels, "channels")
    if reserved != 0:
        raise _malformed("reserved field is not 0")
    pose = _checked_times_and_pose(sent_ns, capture, T)
    head = _FIXED.size + num_levels * _LEVEL.size
    if n < head + SIGNATURE_BYTES:
        raise _malformed(f"{n} bytes: truncated inside the level table")
    shapes = tuple(_LEVEL.unpack_from(data, _FIXED.size + i * _LEVEL.size) for i in range(num_levels))
    if any(not (1 <= h <= MAX_SIDE and 1 <= w <= MAX_SIDE) for h, w in shapes):
        raise _malformed(f"level shapes {shapes}: each side must be 1..{MAX_SIDE}")
    header = MessageHeader(version, FeatureDtype(dtype), key, model, seq, sent_ns, capture, pose,
                           _id_text(seq_id, "sequence id"), _id_text(frame_id, "frame id"), channels, shapes)
    if payload_bytes != header.payload_bytes:
        raise _malformed(f"payload length {payload_bytes}, the shapes need {header.payload_bytes}")
    expected = head + payload_bytes + SIGNATURE_BYTES
    if n != expected:
        raise _malformed(f"{n} bytes, the header announces {expected} "
                         f"({'truncated' if n < expected else 'trailing bytes'})")
    return Message(header, data[:-SIGNATURE_BYTES], data[-SIGNATURE_BYTES:])


_QUANTISATIONS = {code: q for q, code in codec_payload.QUANTISATION_CODES.items()}
#: the smallest version-2 message (one level, no payload)
MIN_CODEC_BYTES = _FIXED2.size + _LEVEL2.size + SIGNATURE_BYTES


def _parse_codec(data: bytes) -> Message:
    """:func:`parse` of a version-2 message (``data`` longer than :data:`MIN_BYTES`, magic and version checked)."""
    n = len(data)
    if n < MIN_CODEC_BYTES:
        raise _malformed(f"{n} bytes, shorter than the smallest version-2 message ({MIN_CODEC_BYTES})")
    (_, version, quant, num_levels, key, model, codec_id, seq, sent_ns, capture, *rest) = _FIXED2.unpack_from(data)
    T, (seq_id, frame_id, channels, flags, num_sent, raw_bytes, payload_bytes) = rest[:16], rest[16:]
    if quant not in _QUANTISATIONS:
        raise _malformed(f"quantisation {quant}, expected one of {sorted(_QUANTISATIONS)}")
    _check_counts(num_levels, channels, "code channels")
    if flags & ~(FLAG_ZSTD | FLAG_SPARSE):
        raise _malformed(f"flags {flags:#x}: unknown bits set")
    pose = _checked_times_and_pose(sent_ns, capture, T)
    head = _FIXED2.size + num_levels * _LEVEL2.size
    if n < head + SIGNATURE_BYTES:
        raise _malformed(f"{n} bytes: truncated inside the level table")
    table = [_LEVEL2.unpack_from(data, _FIXED2.size + i * _LEVEL2.size) for i in range(num_levels)]
    shapes = tuple((h, w) for h, w, _, _ in table)
    if any(not (1 <= h <= MAX_SIDE and 1 <= w <= MAX_SIDE) for h, w in shapes):
        raise _malformed(f"level shapes {shapes}: each side must be 1..{MAX_SIDE}")
    if any(sent not in (0, 1) or reserved for _, _, sent, reserved in table):
        raise _malformed("level table: a sent flag other than 0 / 1 or a reserved byte not 0")
    sent = tuple(i for i, (_, _, flag, _) in enumerate(table) if flag)
    if len(sent) != num_sent or not sent:
        raise _malformed(f"{num_sent} sent levels announced, the level table marks {len(sent)}")
    quantisation, sparse = _QUANTISATIONS[quant], bool(flags & FLAG_SPARSE)
    bound = codec_payload.max_raw_bytes([shapes[i] for i in sent], channels, quantisation, sparse)
    if not 0 < raw_bytes <= bound:
        raise _malformed(f"raw payload length {raw_bytes}, the shapes allow 1..{bound}")
    expected = head + payload_bytes + SIGNATURE_BYTES
    if n != expected:
        raise _malformed(f"{n} bytes, the header announces {expected} "
                         f"({'truncated' if n < expected else 'trailing bytes'})")
    header = MessageHeader(version, None, key, model, seq, sent_ns, capture, pose, _id_text(seq_id, "sequence id"),
                           _id_text(frame_id, "frame id"), channels, shapes, codec_id, quantisation,
                           bool(flags & FLAG_ZSTD), sparse, sent, raw_bytes, payload_bytes)
    payload = data[head:head + payload_bytes]
    try:
        raw = codec_payload.decompress(payload, raw_bytes) if header.compressed else payload
        if len(raw) != raw_bytes:
            raise codec_payload.PayloadError(f"payload of {len(raw)} bytes, the header announces {raw_bytes}")
        coded = codec_payload.unpack(raw, [(i, shapes[i]) for i in sent], channels, quantisation, sparse)
    except codec_payload.PayloadError as exc:
        raise _malformed(str(exc)) from None
    return Message(header, data[:-SIGNATURE_BYTES], data[-SIGNATURE_BYTES:], coded)
