"""The codec's quantiser: code values to float32 / float16 / int8 and back, and its straight-through
estimator for training.

int8 is symmetric with one float32 scale per channel: ``scale_c = max |x_c| / 127`` over the cells sent
(1 when they are all zero), ``q = clamp(round(x / scale_c), -127, 127)`` (round half to even), decoded as
``q * scale_c``; the error of a value is at most ``scale_c / 2``. float16 clamps to +-65504 first; its error
is at most half a float16 unit in the last place. The decoded values are computed one way
(:func:`dequantise`), so the model's simulated round trip (:func:`fake_quantise`) and a received message
give the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from letvic.models.codec_config import Quantisation

INT8_MAX = 127
FLOAT16_MAX = 65504.0


@dataclass
class Quantised:
    """Quantised values of one level.

    Attributes:
        values: (k, n) of the quantisation's dtype (float32, float16 or int8): k channels of n cells.
        scales: (k,) float32 per-channel scales (int8 only, else None).
    """

    values: Tensor
    scales: Tensor | None


def quantise(x: Tensor, mode: Quantisation) -> Quantised:
    """``x`` (k, n) float32 -> :class:`Quantised` (no gradient)."""
    x = x.detach().float()
    if mode is Quantisation.FLOAT32:
        return Quantised(x.contiguous(), None)
    if mode is Quantisation.FLOAT16:
        return Quantised(x.clamp(-FLOAT16_MAX, FLOAT16_MAX).half().contiguous(), None)
    amax = x.abs().amax(dim=1) if x.shape[1] else x.new_zeros(x.shape[0])
    scales = torch.where(amax > 0, amax / INT8_MAX, torch.ones_like(amax)).float()
    q = torch.round(x / scales[:, None]).clamp(-INT8_MAX, INT8_MAX).to(torch.int8)
    return Quantised(q.contiguous(), scales.contiguous())


def dequantise(q: Quantised) -> Tensor:
    """:class:`Quantised` -> (k, n) float32."""
    values = q.values.float()
    return values if q.scales is None else values * q.scales.float()[:, None]


def fake_quantise(x: Tensor, mode: Quantisation) -> Tensor:
    """``x`` (k, n) -> its decoded values, with the gradient of the identity (straight-through estimator)."""
    if mode is Quantisation.FLOAT32:
        return x
    decoded = dequantise(quantise(x, mode)).to(x.dtype)
    return x + (decoded - x).detach()
