"""What the vehicle accepts: signed by a trusted key, fresh, not seen before, of its own model - every refusal counted.

:meth:`MessageGuard.admit` runs the checks in this order, cheapest first and state-changing last:

1. size bound (``oversized``), then the strict layout of :func:`letvic.runtime.message.parse` (``malformed``);
2. the key id is one of the trusted keys and the Ed25519 signature verifies (``forged``);
3. the model id and the map shapes are those of the vehicle's model (``incompatible``);
4. the sender's clock at signing is within ``window_s`` of the receiver's (``stale``: too old, or from the
   future beyond the window - the clocks of both units are assumed synchronised to well under it);
5. the sequence number was not accepted before from that key and is not older than the replay memory
   (``replayed``); a message reordered by the network but new is accepted;
6. the payload is finite (``malformed``).

Only a message that passed all six updates the replay memory. Nothing raises: :meth:`admit` returns the
message or None, and the counts are in :attr:`MessageGuard.rejected`.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass, field

import numpy as np

from letvic.runtime.keys import TrustedKey
from letvic.runtime.message import Message, MessageRejected, Rejection, parse

#: default size bound of a message (bytes): letvic_small's float16 maps are about 0.7 MB
DEFAULT_MAX_BYTES = 16 * 1024 * 1024
#: default time window (s) between the sender's signing clock and the receiver's
DEFAULT_WINDOW_S = 2.0
#: accepted sequence numbers remembered per key
DEFAULT_REPLAY_MEMORY = 1024


@dataclass(frozen=True)
class GuardConfig:
    """Bounds of :class:`MessageGuard`.

    Attributes:
        max_bytes: the size bound. window_s: the time window in seconds.
        replay_memory: accepted sequence numbers remembered per key (older ones are refused as replays).
    """

    max_bytes: int = DEFAULT_MAX_BYTES
    window_s: float = DEFAULT_WINDOW_S
    replay_memory: int = DEFAULT_REPLAY_MEMORY


@dataclass
class _SeenNumbers:
    """The accepted sequence numbers of one key: a min-heap (the oldest is evicted first) and a set."""

    heap: list = field(default_factory=list)
    members: set = field(default_factory=set)


class MessageGuard:
    """Checks received bytes (see the module docstring) and counts each outcome.

    Args:
        trusted: the roadside public keys this vehicle accepts.
        model_id: :func:`letvic.runtime.message.model_id` of the vehicle's model (None: not checked).
        level_shapes: the (channels, rows, cols) of each map the vehicle's model expects (None: not checked).
        config: bounds.
    """

    def __init__(self, trusted: list[TrustedKey], model_id: bytes | None = None,
                 level_shapes: list[tuple[int, int, int]] | None = None, config: GuardConfig = GuardConfig(),
                 codec_id: bytes | None = None) -> None:
        self.keys = {k.key_id: k for k in trusted}
        self.model_id = model_id
        self.codec_id = codec_id  # the vehicle model's codec (None: it has none, version-2 messages are refused)
        self.level_shapes = None if level_shapes is None else [tuple(s) for s in level_shapes]
        self.config = config
        self.accepted = 0
        self.rejected: dict[Rejection, int] = {r: 0 for r in Rejection}
        self.last_rejection: MessageRejected | None = None
        self._seen: dict[bytes, _SeenNumbers] = {}

    @property
    def received(self) -> int:
        return self.accepted + sum(self.rejected.values())

    def reject(self, reason: Rejection, detail: str = "") -> None:
        """Count a refusal decided before :meth:`admit` saw the bytes (the subscriber refusing an oversized
        payload without copying it)."""
        self.rejected[reason] += 1
        self.last_rejection = MessageRejected(reason, detail)

    def admit(self, data: bytes, received_ns: int | None = None) -> Message | None:
        """The message if it passes every check, else None (the reason counted)."""
        try:
            message = self.check(data, time.time_ns() if received_ns is None else received_ns)
        except MessageRejected as exc:
            self.reject(exc.reason, exc.detail)
            return None
        self.accepted += 1
        return message

    def check(self, data: bytes, received_ns: int) -> Message:
        """The message, or :class:`MessageRejected`; an accepted message is remembered (replays then fail)."""
        message = parse(data, self.config.max_bytes)
        h = message.header
        key = self.keys.get(h.key_id)
        if key is None:
            raise MessageRejected(Rejection.FORGED, f"key id {h.key_id.hex()} is not a trusted key")
        if not key.verifies(message.signature, message.signed):
            raise MessageRejected(Rejection.FORGED, f"the signature does not verify with key {h.key_id.hex()}")
        if self.model_id is not None and h.model_id != self.model_id:
            raise MessageRejected(Rejection.INCOMPATIBLE, f"model id {h.model_id.hex()}, this vehicle runs "
                                                          f"{self.model_id.hex()} (another checkpoint)")
        if h.version != 1 and h.codec_id != self.codec_id:
            raise MessageRejected(Rejection.INCOMPATIBLE, f"codec id {h.codec_id.hex()}, this vehicle's model has "
                                  f"{'no codec' if self.codec_id is None else self.codec_id.hex()}")
        shapes = [(h.channels, rows, cols) for rows, cols in h.level_shapes]
        if h.version != 1 and self.level_shapes is not None:  # a codec's message: k code channels, the maps' sides
            shapes = [(c, rows, cols) for (c, _, _), (rows, cols) in zip(self.level_shapes, h.level_shapes)]
            shapes += [(h.channels, *s) for s in h.level_shapes[len(self.level_shapes):]]
        if self.level_shapes is not None and shapes != self.level_shapes:
            raise MessageRejected(Rejection.INCOMPATIBLE, f"maps {shapes}, the model expects {self.level_shapes}")
        skew_s = (received_ns - h.sent_ns) / 1e9
        if abs(skew_s) > self.config.window_s:
            raise MessageRejected(Rejection.STALE, f"sent {skew_s:+.3f} s from the receiver's clock (window "
                                                   f"{self.config.window_s:g} s)")
        seen = self._seen.setdefault(h.key_id, _SeenNumbers())
        if h.sequence_number in seen.members:
            raise MessageRejected(Rejection.REPLAYED, f"sequence number {h.sequence_number} was accepted before")
        if len(seen.heap) >= self.config.replay_memory and h.sequence_number < seen.heap[0]:
            raise MessageRejected(Rejection.REPLAYED, f"sequence number {h.sequence_number} is older than the "
                                                      f"replay memory ({self.config.replay_memory} numbers)")
        if h.version == 1 and not all(np.isfinite(lv).all() for lv in message.levels()):  # version 2: in parse
            raise MessageRejected(Rejection.MALFORMED, "the feature maps hold a non-finite value")
        seen.members.add(h.sequence_number)
        heapq.heappush(seen.heap, h.sequence_number)
        if len(seen.heap) > self.config.replay_memory:
            seen.members.discard(heapq.heappop(seen.heap))
        return message
