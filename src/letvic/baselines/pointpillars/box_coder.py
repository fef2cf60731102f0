"""The SECOND / PointPillars box encoding: 7 residuals of a box relative to its anchor, and the 2-bin
direction classifier's target and decoding.

A box (and an anchor) is ``(x, y, z, l, w, h, yaw)``: centre in metres, size (l, w, h) in metres,
yaw in radians. With ``d = sqrt(l_a^2 + w_a^2)`` the anchor's BEV diagonal, the residuals are::

    dx = (x - x_a) / d,  dy = (y - y_a) / d,  dz = (z - z_a) / h_a,
    dl = log(l / l_a),   dw = log(w / w_a),   dh = log(h / h_a),   dyaw = yaw - yaw_a

The regression only needs the heading modulo pi (the loss compares sin(yaw_pred - yaw_gt)); the
direction classifier says which half-turn: bin ``floor(((yaw - offset) mod 2 pi) / pi)``.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

#: smallest size (metres) encoded, so log() stays finite for degenerate labels
MIN_SIZE = 1e-3


def encode(boxes: Tensor, anchors: Tensor) -> Tensor:
    """Boxes (..., 7) relative to anchors (..., 7) -> residuals (..., 7) (see the module docstring)."""
    x, y, z, l, w, h, r = boxes.unbind(-1)
    xa, ya, za, la, wa, ha, ra = anchors.unbind(-1)
    d = torch.sqrt(la**2 + wa**2)
    log = lambda v, va: torch.log(v.clamp_min(MIN_SIZE) / va)  # noqa: E731
    return torch.stack([(x - xa) / d, (y - ya) / d, (z - za) / ha, log(l, la), log(w, wa), log(h, ha), r - ra], -1)


def decode(deltas: Tensor, anchors: Tensor) -> Tensor:
    """Inverse of :func:`encode`: residuals (..., 7) + anchors (..., 7) -> boxes (..., 7) (yaw not wrapped)."""
    dx, dy, dz, dl, dw, dh, dr = deltas.unbind(-1)
    xa, ya, za, la, wa, ha, ra = anchors.unbind(-1)
    d = torch.sqrt(la**2 + wa**2)
    return torch.stack([dx * d + xa, dy * d + ya, dz * ha + za, dl.exp() * la, dw.exp() * wa, dh.exp() * ha,
                        dr + ra], -1)


def direction_target(yaw: Tensor, offset: float) -> Tensor:
    """(...,) long direction bin (0 or 1) of headings ``yaw`` (radians)."""
    turn = torch.remainder(yaw - offset, 2 * math.pi)
    return (turn / math.pi).floor().long().clamp(0, 1)


def apply_direction(yaw: Tensor, direction: Tensor, offset: float) -> Tensor:
    """Headings known modulo pi (``yaw``) put into the half-turn ``direction`` (0 / 1), wrapped to [-pi, pi)."""
    half = torch.remainder(yaw - offset, math.pi)
    full = half + offset + math.pi * direction.to(yaw.dtype)
    return torch.remainder(full + math.pi, 2 * math.pi) - math.pi
