"""Start ``letvic vehicle`` and ``letvic roadside`` as two processes and let them replay in step (``letvic cooperate``,
the runtime benchmark, the process-level tests).

:func:`run_pair` starts the vehicle first (it listens), waits for its ``ready`` line (subscribed), then the
roadside (it connects; ready once the vehicle's subscription reached it), then writes one start time to
both standard inputs (``--start-at stdin``), echoes their output with a ``[vehicle]`` / ``[roadside]``
prefix and waits for both. A process that fails, or a pair that outlives the timeout, ends both and raises.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from letvic.errors import LetvicError

#: seconds between the start time being sent and schedule time 0
START_LEAD_S = 1.0
#: seconds a process may take to load its model and open its session before it says ready
READY_TIMEOUT_S = 300.0


def shipped_checkpoint() -> Path:
    """The shipped LET-VIC checkpoint (letvic_small)."""
    return Path(__file__).resolve().parents[1] / "assets" / "models" / "letvic_small.safetensors"


def free_loopback_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Child:
    """One ``letvic`` subcommand in a process whose standard output is echoed with a prefix."""

    def __init__(self, name: str, argv: list[str], echo: bool = True, env: dict | None = None) -> None:
        self.name = name
        self.lines: list[str] = []
        self.ready = threading.Event()
        self.process = subprocess.Popen([sys.executable, "-m", "letvic", *argv], stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, text=True, bufsize=1, env=env)
        self._echo = echo
        self._reader = threading.Thread(target=self._read, name=f"letvic-{name}-stdout", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.process.stdout:
            line = line.rstrip("\n")
            if line == "ready" and not self.ready.is_set():
                self.ready.set()
                continue
            self.lines.append(line)
            if self._echo:
                print(f"[{self.name}] {line}", flush=True)

    def wait_ready(self, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while not self.ready.wait(0.1):
            if self.process.poll() is not None:
                raise LetvicError(f"the {self.name} process exited with status {self.process.returncode} before it "
                                  "was ready (its messages are above)")
            if time.monotonic() > end:
                raise LetvicError(f"the {self.name} process was not ready within {timeout_s:g} s")

    def start(self, unix_s: float) -> None:
        self.process.stdin.write(f"{unix_s!r}\n")
        self.process.stdin.flush()

    def finish(self, timeout_s: float) -> int:
        rc = self.process.wait(timeout=timeout_s)
        self._reader.join(5.0)
        return rc

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


def run_pair(vehicle_argv: list[str], roadside_argv: list[str], timeout_s: float, echo: bool = True,
             env: dict | None = None) -> tuple[Child, Child]:
    """Run both (see the module docstring); returns the two finished children.

    Raises:
        LetvicError: a process exited with a non-zero status, was not ready in time, or the pair timed out.
    """
    env = dict(os.environ if env is None else env)
    env.setdefault("PYTHONUNBUFFERED", "1")
    children: list[Child] = []
    try:
        vehicle = Child("vehicle", vehicle_argv, echo, env)
        children.append(vehicle)
        vehicle.wait_ready(READY_TIMEOUT_S)
        roadside = Child("roadside", roadside_argv, echo, env)
        children.append(roadside)
        roadside.wait_ready(READY_TIMEOUT_S)
        start = time.time() + START_LEAD_S
        for child in children:
            child.start(start)
        end = time.monotonic() + timeout_s
        for child in (roadside, vehicle):
            try:
                rc = child.finish(max(1.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                raise LetvicError(f"the {child.name} process ran longer than {timeout_s:g} s; stopped") from None
            if rc != 0:
                raise LetvicError(f"the {child.name} process exited with status {rc} (its messages are above)")
        return vehicle, roadside
    finally:
        for child in children:
            child.kill()
