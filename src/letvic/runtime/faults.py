"""A faulty link for tests and demos: message loss, added delay, reordering and duplicates on the sending side.

:class:`FaultyLink` wraps the roadside's send function (``letvic roadside --drop 0.1 --delay-ms 300
--reorder 0.2 --duplicate 0.1``; the fault tests): each message is, independently and from a seeded
random generator,

- dropped with probability ``drop``;
- otherwise delivered after ``delay_s``, plus ``reorder_delay_s`` with probability ``reorder`` (the
  messages sent meanwhile overtake it: the vehicle receives them out of order);
- and, with probability ``duplicate``, delivered a second time ``duplicate_after_s`` later (the vehicle's
  guard refuses the copy as a replay).

Delayed messages are delivered by one background thread in due order; :meth:`FaultyLink.close` delivers
what is still due within ``flush_s`` and stops. With every probability 0 and no delay, ``send`` is the
wrapped function called directly. What happened is counted in :class:`FaultCounts`.
"""

from __future__ import annotations

import heapq
import itertools
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class FaultPlan:
    """What the link does to each message (see the module docstring); all off by default."""

    drop: float = 0.0
    delay_s: float = 0.0
    reorder: float = 0.0
    reorder_delay_s: float = 0.25
    duplicate: float = 0.0
    duplicate_after_s: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop", "reorder", "duplicate"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {getattr(self, name)}")
        for name in ("delay_s", "reorder_delay_s", "duplicate_after_s"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    @property
    def active(self) -> bool:
        return bool(self.drop or self.delay_s or self.reorder or self.duplicate)

    def describe(self) -> str:
        parts = [f"drop {self.drop:g}" if self.drop else "",
                 f"delay {1000 * self.delay_s:g} ms" if self.delay_s else "",
                 f"reorder {self.reorder:g}" if self.reorder else "",
                 f"duplicate {self.duplicate:g}" if self.duplicate else ""]
        return ", ".join(p for p in parts if p) or "none"


@dataclass
class FaultCounts:
    """Messages given to the link, dropped, held back to be overtaken, duplicated, delivered."""

    offered: int = 0
    dropped: int = 0
    reordered: int = 0
    duplicated: int = 0
    delivered: int = 0


class FaultyLink:
    """``send`` with the faults of ``plan`` (see the module docstring).

    Args:
        send: delivers one message (the publisher's ``send``).
        plan: the faults.
    """

    def __init__(self, send: Callable[[bytes], None], plan: FaultPlan) -> None:
        self._send = send
        self.plan = plan
        self.counts = FaultCounts()
        self._rng = random.Random(plan.seed)
        self._heap: list[tuple[float, int, bytes]] = []
        self._order = itertools.count()
        self._cv = threading.Condition()
        self._closed = False
        self._thread: threading.Thread | None = None
        if plan.delay_s or plan.reorder or plan.duplicate:
            self._thread = threading.Thread(target=self._deliver_loop, name="letvic-faulty-link", daemon=True)
            self._thread.start()

    def send(self, data: bytes) -> None:
        """Offer one message to the link."""
        self.counts.offered += 1
        p = self.plan
        if p.drop and self._rng.random() < p.drop:
            self.counts.dropped += 1
            return
        if self._thread is None:
            self._deliver(data)
            return
        now = time.monotonic()
        due = now + p.delay_s
        if p.reorder and self._rng.random() < p.reorder:
            due += p.reorder_delay_s
            self.counts.reordered += 1
        self._schedule(due, data)
        if p.duplicate and self._rng.random() < p.duplicate:
            self.counts.duplicated += 1
            self._schedule(due + p.duplicate_after_s, data)

    def _schedule(self, due: float, data: bytes) -> None:
        with self._cv:
            heapq.heappush(self._heap, (due, next(self._order), data))
            self._cv.notify()

    def _deliver(self, data: bytes) -> None:
        self._send(data)
        self.counts.delivered += 1

    def _deliver_loop(self) -> None:
        while True:
            with self._cv:
                while not self._closed and (not self._heap or self._heap[0][0] > time.monotonic()):
                    self._cv.wait(None if not self._heap else max(0.0, self._heap[0][0] - time.monotonic()))
                if self._closed:
                    return
                _, _, data = heapq.heappop(self._heap)
            self._deliver(data)

    def close(self, flush_s: float = 1.0) -> None:
        """Deliver what falls due within ``flush_s`` seconds, then stop (later messages are lost)."""
        if self._thread is None:
            return
        end = time.monotonic() + flush_s
        while time.monotonic() < end:
            with self._cv:
                if not self._heap:
                    break
            time.sleep(0.01)
        with self._cv:
            self._closed = True
            self._cv.notify()
        self._thread.join(timeout=5.0)
