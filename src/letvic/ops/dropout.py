"""Dropout whose CPU mask costs a quarter of the random draws of ``torch.nn.Dropout``'s.

On CPU, ``torch.nn.functional.dropout`` draws one Bernoulli variate per element (``bernoulli_``, a scalar
loop over the generator): about 3.5 % of a `small` training step (docs/training.md "Throughput", session 19).
:func:`dropout` instead fills a quarter as many 64-bit words from the same generator (``random_``, which is
uniform over [0, 2^63)) and reads each word as four 16-bit lanes: three of 16 uniform bits and the top one of
15 (bit 63 is always 0). An element is kept where its lane is at or above the threshold, so every element is
dropped independently with probability ``round(p x 2^15) / 2^15`` - ``p`` to within 2^-16 (for p = 0.1,
0.100006) - and the kept ones are scaled by 1 / (1 - that probability): the expectation is exact. Everything
else (training / eval, the gradient, the global generator that ``torch.manual_seed`` seeds and checkpoints
restore) is as ``torch.nn.Dropout``; other devices, tensors of fewer than ``MIN_ELEMENTS`` elements (where
the extra tensor operations cost more than the draws save) and a ``p`` that the grid would round to 0 or 1 use
``torch.nn.functional.dropout`` itself.
"""

from __future__ import annotations

import sys

import torch
import torch.nn.functional as F
from torch import Tensor, nn

_LANE_BITS = 16
_TOP_LANE = 3 if sys.byteorder == "little" else 0  # the int16 lane of a word that holds bits 48-63
#: smaller tensors go to ``torch.nn.functional.dropout`` (a (1, 150, 64) one is faster there)
MIN_ELEMENTS = 16384
_thresholds: dict[tuple[int, str], Tensor] = {}


def _steps(p: float) -> int:
    """``p`` in steps of 2^-15: the lanes' threshold."""
    return round(p * 2 ** (_LANE_BITS - 1))


def drop_probability(p: float) -> float:
    """The probability with which :func:`dropout` on CPU drops an element: ``p`` on a grid of 2^-15."""
    return _steps(p) / 2 ** (_LANE_BITS - 1)


def keep_mask(shape: torch.Size | tuple[int, ...], p: float, device: torch.device | str = "cpu") -> Tensor:
    """A bool mask of ``shape``, each element False with probability :func:`drop_probability` (p), drawn
    from the default generator of ``device`` (four elements per 64-bit word)."""
    n = 1
    for s in shape:
        n *= int(s)
    steps = _steps(p)
    thresholds = _thresholds.get((steps, str(device)))
    if thresholds is None:
        # three lanes uniform over [-2^15, 2^15), the top one over [0, 2^15): the same share below each threshold
        thresholds = torch.full((4,), 2 * steps - 2 ** (_LANE_BITS - 1), dtype=torch.int16, device=device)
        thresholds[_TOP_LANE] = steps
        _thresholds[(steps, str(device))] = thresholds
    words = torch.empty((n + 3) // 4, dtype=torch.int64, device=device).random_()
    lanes = words.view(torch.int16).view(-1, 4)
    return (lanes >= thresholds).view(-1)[:n].view(shape)


def dropout(x: Tensor, p: float, training: bool = True) -> Tensor:
    """``torch.nn.functional.dropout(x, p, training)``, with :func:`keep_mask` on CPU (module docstring).

    Args:
        x: any shape, floating point.
        p: drop probability in [0, 1).
        training: False returns ``x`` itself.
    """
    if not training or p == 0.0:
        return x
    q = drop_probability(p)
    if (x.device.type != "cpu" or not 0.0 < q < 1.0 or not x.is_floating_point()  # p within 2^-16 of 0 or 1 too
            or x.numel() < MIN_ELEMENTS):
        return F.dropout(x, p, training)
    return x * keep_mask(x.shape, p).to(x.dtype).mul_(1.0 / (1.0 - q))


class Dropout(nn.Module):
    """Drop-in ``torch.nn.Dropout`` (no parameters, same state dict) that uses :func:`dropout`."""

    def __init__(self, p: float = 0.5) -> None:
        super().__init__()
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"dropout probability must be in [0, 1], got {p}")
        self.p = float(p)

    def forward(self, x: Tensor) -> Tensor:
        return dropout(x, self.p, self.training)

    def extra_repr(self) -> str:
        return f"p={self.p}"
