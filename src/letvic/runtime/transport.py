"""The transport: eclipse-zenoh sessions in peer mode, a publisher of message bytes and a receive inbox.

:class:`Endpoints` is what the ``--listen`` / ``--connect`` / ``--scout`` / ``--zenoh-config`` flags say:
zenoh endpoints such as ``tcp/127.0.0.1:7447`` this session listens on or connects to (a peer or a
``zenohd`` router), whether multicast scouting may find peers on the LAN (off unless asked: nothing
leaves the machine unasked), and an optional zenoh JSON5 configuration file the flags are applied on top
of (for client mode, TLS, access control, ...). Connecting retries (every 0.2 s at first, at most every 1
s), so either program may start first and a restarted roadside reconnects.

:class:`Inbox` is filled by the subscriber's callback (a zenoh thread): the receive time is taken there,
a payload above the size bound is counted and not copied, and at most ``capacity`` messages wait (the
oldest is dropped and counted when the vehicle falls behind). The vehicle drains it at each frame.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from letvic.errors import ConfigError

#: the zenoh key expression messages are published on
DEFAULT_TOPIC = "letvic/roadside/features"
#: where the vehicle listens and the roadside connects when no endpoint flag is given
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class Endpoints:
    """Where a session listens and connects (see the module docstring)."""

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    scout: bool = False
    config_file: str | None = None

    def zenoh_config(self):
        """The ``zenoh.Config`` of these endpoints (peer mode)."""
        import zenoh

        if self.config_file is not None:
            path = Path(self.config_file)
            if not path.is_file():
                raise ConfigError(f"--zenoh-config {path}: no such file")
            try:
                config = zenoh.Config.from_file(str(path))
            except Exception as exc:  # zenoh.ZError: the file does not parse
                raise ConfigError(f"--zenoh-config {path}: {_first_line(exc)}") from None
        else:
            config = zenoh.Config()
            config.insert_json5("mode", '"peer"')
        settings = [("scouting/multicast/enabled", json.dumps(self.scout)),
                    ("connect/retry", json.dumps({"period_init_ms": 200, "period_max_ms": 1000,
                                                  "period_increase_factor": 2}))]
        if self.listen or self.config_file is None:
            settings.append(("listen/endpoints", json.dumps(list(self.listen))))
        if self.connect or self.config_file is None:
            settings.append(("connect/endpoints", json.dumps(list(self.connect))))
        for key, value in settings:
            try:
                config.insert_json5(key, value)
            except Exception as exc:  # zenoh.ZError: a malformed endpoint
                raise ConfigError(f"{_flag(key)} {value}: {_first_line(exc)}") from None
        return config


def _flag(key: str) -> str:
    return {"listen/endpoints": "--listen", "connect/endpoints": "--connect"}.get(key, key)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__).split(" at /")[0][:200]


def open_session(endpoints: Endpoints):
    """An open zenoh session (close it with ``.close()``).

    Raises:
        ConfigError: an endpoint that does not parse or cannot be listened on (named).
    """
    import zenoh

    config = endpoints.zenoh_config()
    try:
        return zenoh.open(config)
    except Exception as exc:  # zenoh.ZError
        where = ", ".join([*(f"--listen {e}" for e in endpoints.listen),
                           *(f"--connect {e}" for e in endpoints.connect)])
        raise ConfigError(f"{where or 'zenoh session'}: cannot open ({_first_line(exc)})") from None


class Publisher:
    """Publishes message bytes on ``topic`` (a slow or absent subscriber drops, never blocks the sender)."""

    def __init__(self, session, topic: str = DEFAULT_TOPIC) -> None:
        import zenoh

        self._publisher = session.declare_publisher(topic, congestion_control=zenoh.CongestionControl.DROP)

    def send(self, data: bytes) -> None:
        self._publisher.put(data)

    def matched(self) -> bool:
        """Whether a subscriber is reachable (the vehicle is connected and subscribed)."""
        return bool(self._publisher.matching_status.matching)

    def wait_matched(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a subscriber; whether one matched."""
        end = time.monotonic() + timeout_s
        while not self.matched():
            if time.monotonic() > end:
                return False
            time.sleep(0.05)
        return True

    def close(self) -> None:
        self._publisher.undeclare()


class Inbox:
    """Received messages waiting for the vehicle: ``(received_ns, bytes)``, thread-safe (see the module docstring).

    Args:
        max_bytes: payloads longer than this are counted in ``oversized`` and not copied.
        capacity: messages kept at most (older ones dropped, counted in ``overflowed``).
    """

    def __init__(self, max_bytes: int, capacity: int = 64) -> None:
        self.max_bytes = max_bytes
        self._queue: deque[tuple[int, bytes]] = deque()
        self._capacity = capacity
        self._lock = threading.Lock()
        self.oversized = 0
        self.overflowed = 0
        self.bytes = 0

    def push(self, data, received_ns: int | None = None) -> None:
        """Add one payload (bytes or a ``zenoh.ZBytes``)."""
        received_ns = time.time_ns() if received_ns is None else received_ns
        n = len(data)
        with self._lock:
            self.bytes += n
            if n > self.max_bytes:
                self.oversized += 1
                return
        raw = data if isinstance(data, bytes) else data.to_bytes()
        with self._lock:
            if len(self._queue) >= self._capacity:
                self._queue.popleft()
                self.overflowed += 1
            self._queue.append((received_ns, raw))

    def drain(self) -> list[tuple[int, bytes]]:
        """Everything waiting, oldest first (the inbox is then empty)."""
        with self._lock:
            items = list(self._queue)
            self._queue.clear()
        return items

    def take_oversized(self) -> int:
        """Oversized payloads counted since the last call."""
        with self._lock:
            n, self.oversized = self.oversized, 0
        return n


class Subscriber:
    """Fills an :class:`Inbox` with what arrives on ``topic``."""

    def __init__(self, session, inbox: Inbox, topic: str = DEFAULT_TOPIC) -> None:
        self.inbox = inbox
        self._subscriber = session.declare_subscriber(topic, lambda sample: inbox.push(sample.payload))

    def close(self) -> None:
        self._subscriber.undeclare()
