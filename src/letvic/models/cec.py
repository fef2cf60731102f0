"""Calibration Error Compensation (paper Eq. 6-9): metric (dx, dy) offsets of each side's reference points.

The offsets are added, in metres and in that side's LiDAR frame, to the projected reference points
BEFORE they are normalised to the side's pseudo-image. One module serves all encoder layers (a
calibration error belongs to the frame, not to a layer). Modes (:class:`CECMode`):

- ``NONE``: no offsets.
- ``GLOBAL``: one learnable (dx, dy) per side, zero-initialised (the release has the same 2 x 2
  parameter but leaves it uninitialised, then xavier-initialises it to about +-1.2 m).
- ``PER_QUERY``: a learnable (dx, dy) per BEV cell and side (Eq. 6-7 index offsets per point),
  zero-initialised.
- ``PREDICTED``: a small head reads the BEV query and, for every side, the side feature sampled at
  the query's uncorrected reference point, and predicts each side's (dx, dy) per query. Its output
  layer is zero-initialised, so at initialisation it equals ``NONE``; unlike a fixed parameter it can
  follow an error that changes from sequence to sequence.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from letvic.models.config import CECMode


class CalibrationCompensation(nn.Module):
    """Per-side metric offsets (B, Q, S, 2) for the VIC cross-attention reference points."""

    def __init__(self, mode: CECMode, num_sides: int, num_queries: int, embed_dims: int,
                 hidden_dims: int | None = None) -> None:
        super().__init__()
        if not isinstance(mode, CECMode):
            raise ValueError(f"CEC mode must be a CECMode, one of {[m.value for m in CECMode]}; got {mode!r}")
        self.mode, self.num_sides, self.num_queries = mode, num_sides, num_queries
        match mode:
            case CECMode.NONE:
                pass
            case CECMode.GLOBAL:
                self.offset = nn.Parameter(torch.zeros(num_sides, 2))
            case CECMode.PER_QUERY:
                self.offset = nn.Parameter(torch.zeros(num_queries, num_sides, 2))
            case CECMode.PREDICTED:
                hidden = hidden_dims or embed_dims
                self.head = nn.Sequential(nn.Linear((1 + num_sides) * embed_dims, hidden), nn.ReLU(inplace=True),
                                          nn.Linear(hidden, num_sides * 2))
                nn.init.zeros_(self.head[-1].weight)
                nn.init.zeros_(self.head[-1].bias)

    @property
    def needs_features(self) -> bool:
        """True when :meth:`forward` reads the sampled side features (PREDICTED)."""
        return self.mode is CECMode.PREDICTED

    def forward(self, query: Tensor, sampled: list[Tensor] | None = None) -> Tensor | None:
        """Offsets in metres of every side's reference points.

        Args:
            query: (B, Q, C) BEV queries (with positional encoding), Q = the encoder's H * W.
            sampled: PREDICTED only: per present side (vehicle first) (B, Q, C) features sampled at the
                uncorrected reference points (zero where the side does not see the query); absent
                sides are zero-filled.

        Returns:
            (B, Q, num_sides, 2) metres (dx, dy) in each side's LiDAR frame, or None for NONE.
        """
        b, q, c = query.shape
        match self.mode:
            case CECMode.NONE:
                return None
            case CECMode.GLOBAL:
                return self.offset.view(1, 1, self.num_sides, 2).expand(b, q, -1, -1)
            case CECMode.PER_QUERY:
                if q != self.num_queries:
                    raise ValueError(f"per-query CEC was built for {self.num_queries} BEV queries, got {q}")
                return self.offset.unsqueeze(0).expand(b, -1, -1, -1)
            case CECMode.PREDICTED:
                if sampled is None:
                    raise ValueError("predicted CEC needs the sampled side features")
                feats = list(sampled) + [query.new_zeros(b, q, c)] * (self.num_sides - len(sampled))
                return self.head(torch.cat([query, *feats], dim=-1)).view(b, q, self.num_sides, 2)
        raise AssertionError(self.mode)


def sample_level(level: Tensor, ref: Tensor) -> Tensor:
    """Bilinear sample of one feature map at normalised points (0 / 1 = map edges, zero outside).

    Args:
        level: (B, C, H, W).
        ref: (B, Q, 2) normalised (x, y).

    Returns:
        (B, Q, C).
    """
    grid = (2.0 * ref.to(level.dtype) - 1.0).unsqueeze(2)  # (B, Q, 1, 2)
    out = F.grid_sample(level, grid, mode="bilinear", padding_mode="zeros", align_corners=False)  # (B, C, Q, 1)
    return out[..., 0].transpose(1, 2)
