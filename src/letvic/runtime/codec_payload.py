"""The payload of a version-2 message (a codec's coded levels) and its lossless zstandard stage.

Raw layout, little-endian, the sent levels in ascending level order, each::

    mask     ceil(rows x cols / 8) B, only when the message is sparse: one bit per cell in row-major order
             (numpy ``packbits``, little bit order), the bits past rows x cols zero
    scales   k x float32, only for int8: the per-channel scales
    values   k x n values of the quantisation's dtype (float32, float16, int8), channel-major; n = rows x cols
             (dense) or the number of set mask bits

The raw payload is then compressed as one zstandard frame (the header's compressed flag; zstd level from
``MessageConfig.zstd_level``, 0: sent raw). :func:`unpack` refuses (:class:`PayloadError`) a frame that does
not decompress to exactly the announced length, a length the shapes cannot have, set bits past the last
cell, a non-finite or non-positive scale, a non-finite value.
"""

from __future__ import annotations

import numpy as np
import torch
import zstandard

from letvic.models.codec import CodedLevel
from letvic.models.codec_config import Quantisation
from letvic.models.codec_quantise import Quantised

#: the payload number type of each quantisation (little-endian), and its header code
DTYPES = {Quantisation.FLOAT32: np.dtype("<f4"), Quantisation.FLOAT16: np.dtype("<f2"),
          Quantisation.INT8: np.dtype("i1")}
QUANTISATION_CODES = {Quantisation.FLOAT16: 1, Quantisation.FLOAT32: 2, Quantisation.INT8: 3}
_SCALE = np.dtype("<f4")


class PayloadError(ValueError):
    """A payload that does not match its header (the message parser turns it into MALFORMED)."""


def mask_bytes(shape: tuple[int, int]) -> int:
    return (shape[0] * shape[1] + 7) // 8


def max_raw_bytes(shapes: list[tuple[int, int]], channels: int, quantisation: Quantisation, sparse: bool) -> int:
    """The longest raw payload these sent-level shapes can have (every cell sent)."""
    item = DTYPES[quantisation].itemsize
    scales = channels * _SCALE.itemsize if quantisation is Quantisation.INT8 else 0
    return sum((mask_bytes(s) if sparse else 0) + scales + channels * s[0] * s[1] * item for s in shapes)


def pack(coded: list[CodedLevel], quantisation: Quantisation, sparse: bool) -> bytes:
    """The raw payload of ``coded`` (the codec's :meth:`~letvic.models.codec.MessageCodec.encode`)."""
    dtype, parts = DTYPES[quantisation], []
    for item in coded:
        if sparse:
            mask = item.mask if item.mask is not None else torch.ones(item.shape, dtype=torch.bool)
            parts.append(np.packbits(mask.cpu().numpy().reshape(-1), bitorder="little").tobytes())
        if quantisation is Quantisation.INT8:
            parts.append(item.quantised.scales.cpu().numpy().astype(_SCALE).tobytes())
        parts.append(item.quantised.values.cpu().numpy().astype(dtype).tobytes())
    return b"".join(parts)


def compress(raw: bytes, level: int) -> bytes:
    """One zstandard frame of ``raw`` (deterministic for the same bytes and level); ``level`` 0: ``raw``."""
    return zstandard.ZstdCompressor(level=level, write_content_size=True, write_checksum=False).compress(raw) \
        if level > 0 else raw


def decompress(data: bytes, raw_bytes: int) -> bytes:
    """The raw payload of a zstandard frame that must hold exactly ``raw_bytes`` bytes."""
    try:
        raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=raw_bytes)
    except zstandard.ZstdError as exc:
        raise PayloadError(f"the payload is not a zstandard frame of {raw_bytes} bytes ({exc})") from None
    if len(raw) != raw_bytes:
        raise PayloadError(f"the payload decompresses to {len(raw)} bytes, the header announces {raw_bytes}")
    return raw


def unpack(raw: bytes, levels: list[tuple[int, tuple[int, int]]], channels: int, quantisation: Quantisation,
           sparse: bool) -> list[CodedLevel]:
    """The coded levels of a raw payload; ``levels``: (level index, (rows, cols)) of each sent level."""
    dtype, offset, out = DTYPES[quantisation], 0, []

    def take(n: int) -> bytes:
        nonlocal offset
        if offset + n > len(raw):
            raise PayloadError(f"the payload ends at byte {len(raw)}, its layout needs more ({offset + n})")
        chunk = raw[offset:offset + n]
        offset += n
        return chunk

    for level, shape in levels:
        cells, mask = shape[0] * shape[1], None
        if sparse:
            bits = np.unpackbits(np.frombuffer(take(mask_bytes(shape)), dtype=np.uint8), bitorder="little")
            if bits[cells:].any():
                raise PayloadError(f"level {level}: mask bits set past its {cells} cells")
            mask = torch.from_numpy(bits[:cells].astype(bool).reshape(shape))
            cells = int(mask.sum())
        scales = None
        if quantisation is Quantisation.INT8:
            s = np.frombuffer(take(channels * _SCALE.itemsize), dtype=_SCALE)
            if not (np.isfinite(s).all() and (s > 0).all()):
                raise PayloadError(f"level {level}: an int8 scale is not finite and positive")
            scales = torch.from_numpy(s.astype(np.float32))
        v = np.frombuffer(take(channels * cells * dtype.itemsize), dtype=dtype).reshape(channels, cells)
        if quantisation is not Quantisation.INT8 and not np.isfinite(v).all():
            raise PayloadError(f"level {level}: a value is not finite")
        values = torch.from_numpy(v.astype(dtype.newbyteorder("=")))
        out.append(CodedLevel(level, shape, mask, Quantised(values, scales)))
    if offset != len(raw):
        raise PayloadError(f"{len(raw) - offset} bytes after the last level")
    return out
