"""What a cooperative baseline's infrastructure sends per frame, serialised: the bytes that are counted.

A message is a few named tensors and a few float scalars (timestamps). :func:`serialise` writes them
as one safetensors blob (a JSON header with the names, dtypes, shapes and scalars, then the raw
little-endian tensor bytes), the same format as the checkpoints; :func:`deserialise` reads it back
and checks it. The cost table's "bytes sent per frame" of FFNet and V2VNet is ``len(serialise(...))``
of the message the detector actually fused, so headers and scalars are counted too. Tensors can be
sent at float32 (as computed) or float16 (half the payload).
"""

from __future__ import annotations

import json

import safetensors
import torch
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import Tensor

from letvic.errors import DataFormatError

_SCALARS = "letvic_scalars"


def serialise(tensors: dict[str, Tensor], scalars: dict[str, float], dtype: torch.dtype = torch.float32) -> bytes:
    """One blob of ``tensors`` (cast to ``dtype``, contiguous, on the CPU) and float ``scalars``."""
    payload = {k: v.detach().to("cpu", dtype).contiguous() for k, v in tensors.items()}
    return st_save(payload, metadata={_SCALARS: json.dumps({k: float(v) for k, v in scalars.items()})})


def deserialise(blob: bytes, tensors: tuple[str, ...], scalars: tuple[str, ...],
                what: str = "message") -> tuple[dict[str, Tensor], dict[str, float]]:
    """Inverse of :func:`serialise`: every tensor of the blob (float32) and the scalars; ``tensors`` and
    ``scalars`` name those that must be there.

    Raises:
        DataFormatError: not a safetensors blob, or a named tensor / scalar missing.
    """
    try:
        data = st_load(blob)
        header_len = int.from_bytes(blob[:8], "little")
        meta = json.loads(blob[8:8 + header_len]).get("__metadata__", {})
        values = json.loads(meta.get(_SCALARS, "{}"))
    except (ValueError, TypeError, safetensors.SafetensorError, json.JSONDecodeError) as exc:
        raise DataFormatError(what, f"not a serialised message ({exc})") from None
    missing = [k for k in tensors if k not in data] + [k for k in scalars if k not in values]
    if missing:
        raise DataFormatError(what, f"the message has no {missing}", field=missing[0])
    return {k: v.float() for k, v in data.items()}, {k: float(v) for k, v in values.items()}
