"""FFNet's message: what the infrastructure sends per frame (the latent map and the latent flow).

``latent_map`` is the compressed infrastructure map of its sweep at t1 and ``latent_flow`` the
compressed feature flow from t0 to t1 (None from a stage-1 model, or when no previous sweep was
close enough: then only the map is sent); ``timestamp`` is t1 and ``pair_gap_s`` t1 - t0 (seconds),
which the vehicle needs for the extrapolation factor. :meth:`FFNetMessage.to_bytes` is the
serialised form (:mod:`letvic.baselines.message`) whose length is the cost table's bytes per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from letvic.baselines.message import deserialise, serialise


@dataclass
class FFNetMessage:
    """Attributes:
    latent_map: (1, L, h, w) compressed map at t1.
    latent_flow: (1, L, h, w) compressed flow per (t1 - t0), or None.
    timestamp: t1, seconds.
    pair_gap_s: t1 - t0 in seconds (0.0 without flow).
    """

    latent_map: Tensor
    latent_flow: Tensor | None
    timestamp: float
    pair_gap_s: float = 0.0

    @property
    def summary(self) -> str:
        """What is sent, in words ("latent map + latent flow, 12 x 32 x 32 each")."""
        shape = " x ".join(str(n) for n in self.latent_map.shape[1:])
        return f"latent map + latent flow, {shape} each" if self.latent_flow is not None else f"latent map, {shape}"

    def to_bytes(self, dtype: torch.dtype = torch.float32) -> bytes:
        """The serialised message (tensors at ``dtype``)."""
        tensors = {"latent_map": self.latent_map}
        if self.latent_flow is not None:
            tensors["latent_flow"] = self.latent_flow
        return serialise(tensors, {"timestamp": self.timestamp, "pair_gap_s": self.pair_gap_s}, dtype)

    @classmethod
    def from_bytes(cls, blob: bytes) -> FFNetMessage:
        """Inverse of :meth:`to_bytes` (float32 tensors). Raises DataFormatError on a bad blob."""
        tensors, scalars = deserialise(blob, ("latent_map",), ("timestamp", "pair_gap_s"), "FFNet message")
        return cls(tensors["latent_map"], tensors.get("latent_flow"), scalars["timestamp"], scalars["pair_gap_s"])
