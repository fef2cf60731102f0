"""The 10-value box code the heads regress and the criterion compares (``cx, cy, log w, log l, cz, log h,
sin yaw, cos yaw, vx, vy``).

Two tensor layouts are used throughout the model:

- **box tensor** ``(..., 9)``: ``cx, cy, cz, l, w, h, yaw, vx, vy`` - the fields of
  :class:`letvic.geometry.boxes.Boxes3D` in order (centre metres, size (l, w, h) metres, yaw radians,
  velocity m/s), so :func:`boxes_to_tensor` / :func:`tensor_to_boxes` are lossless.
- **box code** ``(..., 10)``: the regression target. Centres stay metric (the decoder writes the
  refined reference point into entries 0, 1, 4), sizes are logs, the heading is (sin, cos).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from letvic.geometry.boxes import Boxes3D

CODE_SIZE = 10
BOX_SIZE = 9
#: positions of cx, cy, cz inside the code
CENTER_SLOTS = (0, 1, 4)
#: smallest size (metres) encoded, so log() stays finite for degenerate labels
MIN_SIZE = 1e-3


def encode(boxes: Tensor) -> Tensor:
    """Box tensor (..., 9) ``cx, cy, cz, l, w, h, yaw, vx, vy`` -> code (..., 10)."""
    if boxes.shape[-1] != BOX_SIZE:
        raise ValueError(f"box tensor must end in {BOX_SIZE} values, got shape {tuple(boxes.shape)}")
    cx, cy, cz, l, w, h, yaw, vx, vy = boxes.unbind(-1)
    log = lambda v: torch.log(v.clamp_min(MIN_SIZE))  # noqa: E731
    return torch.stack([cx, cy, log(w), log(l), cz, log(h), torch.sin(yaw), torch.cos(yaw), vx, vy], dim=-1)


def decode(code: Tensor) -> Tensor:
    """Code (..., 10) -> box tensor (..., 9); yaw = atan2(sin, cos) in (-pi, pi]."""
    if code.shape[-1] != CODE_SIZE:
        raise ValueError(f"box code must end in {CODE_SIZE} values, got shape {tuple(code.shape)}")
    cx, cy, lw, ll, cz, lh, s, c, vx, vy = code.unbind(-1)
    return torch.stack([cx, cy, cz, ll.exp(), lw.exp(), lh.exp(), torch.atan2(s, c), vx, vy], dim=-1)


def boxes_to_tensor(boxes: Boxes3D, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32) -> Tensor:
    """:class:`Boxes3D` (N boxes) -> box tensor (N, 9)."""
    arr = np.concatenate([boxes.center, boxes.size, boxes.yaw[:, None], boxes.velocity], axis=1)
    return torch.as_tensor(arr.reshape(-1, BOX_SIZE), dtype=dtype, device=device)


def tensor_to_boxes(boxes: Tensor, frame: str = "vehicle_lidar") -> Boxes3D:
    """Box tensor (N, 9) -> :class:`Boxes3D` in ``frame`` (float64 numpy)."""
    b = boxes.detach().to("cpu", torch.float64).reshape(-1, BOX_SIZE).numpy()
    return Boxes3D(b[:, 0:3], b[:, 3:6], b[:, 6], b[:, 7:9], frame)
