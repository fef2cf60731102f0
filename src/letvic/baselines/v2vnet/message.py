"""V2VNet's message: the infrastructure node's initial state (its shrunk BEV map) and its time.

The message-passing rounds run on the receiver (as in OpenCOOD, where the ego computes the whole
graph from the states it received), so one map per frame is sent. :meth:`V2VNetMessage.to_bytes`
is the serialised form (:mod:`letvic.baselines.message`) whose length is the cost table's bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from letvic.baselines.message import deserialise, serialise


@dataclass
class V2VNetMessage:
    """Attributes: state (1, C, h, w) the infrastructure node state; timestamp: its sweep time (s)."""

    state: Tensor
    timestamp: float

    @property
    def summary(self) -> str:
        """What is sent, in words ("infrastructure node state, 32 x 32 x 32")."""
        return "infrastructure node state, " + " x ".join(str(n) for n in self.state.shape[1:])

    def to_bytes(self, dtype: torch.dtype = torch.float32) -> bytes:
        """The serialised message (the state at ``dtype``)."""
        return serialise({"state": self.state}, {"timestamp": self.timestamp}, dtype)

    @classmethod
    def from_bytes(cls, blob: bytes) -> V2VNetMessage:
        """Inverse of :meth:`to_bytes` (float32). Raises DataFormatError on a bad blob."""
        tensors, scalars = deserialise(blob, ("state",), ("timestamp",), "V2VNet message")
        return cls(tensors["state"], scalars["timestamp"])
