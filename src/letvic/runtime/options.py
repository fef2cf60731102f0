"""The command-line flags ``letvic roadside`` and ``letvic vehicle`` share: transport, replay, start, threads.

``--start-at`` says when schedule time 0 is on the wall clock: ``now`` (once the program is ready), a
Unix time in seconds (two machines with synchronised clocks given the same value replay in step), or
``stdin`` (the program prints ``ready`` on its standard output, then reads the Unix time from a line of
its standard input: how ``letvic cooperate`` starts both at once).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from letvic.errors import ConfigError
from letvic.runtime.transport import DEFAULT_ENDPOINT, DEFAULT_TOPIC, Endpoints


def add_common_arguments(p: argparse.ArgumentParser, listens_by_default: bool) -> None:
    """The shared flags; ``listens_by_default``: with no endpoint flag the program listens on (True) or
    connects to (False) :data:`~letvic.runtime.transport.DEFAULT_ENDPOINT`."""
    from letvic.arguments import number

    default = ("listens on" if listens_by_default else "connects to") + f" {DEFAULT_ENDPOINT}"
    p.add_argument("--checkpoint", required=True, help="LET-VIC weights (.safetensors); both sides load the same one")
    p.add_argument("--data", required=True, metavar="ROOT", help="V2X-Seq-SPD (or V2X-Sim) root to replay")
    p.add_argument("--split", default="val", help="train, val, test or all (default val)")
    p.add_argument("--speed", type=number(float, above=0), default=1.0,
                   help="replay speed: recorded seconds per wall second (default 1, real time)")
    net = p.add_argument_group("transport (eclipse-zenoh, peer mode)",
                               f"with none of these flags the program {default} (this machine only)")
    net.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                     help="zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    net.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                     help="zenoh endpoint of the other program or of a zenohd router, e.g. tcp/10.0.0.2:7447 "
                          "(repeatable)")
    net.add_argument("--scout", action="store_true", help="let multicast scouting find peers on the LAN (off)")
    net.add_argument("--zenoh-config", metavar="FILE", default=None,
                     help="a zenoh JSON5 configuration file the flags above are applied on top of")
    net.add_argument("--topic", default=DEFAULT_TOPIC, help=f"zenoh key expression (default {DEFAULT_TOPIC})")
    p.add_argument("--start-at", default="now", metavar="WHEN",
                   help="when the replay starts: now, a Unix time in seconds, or stdin (print 'ready', read it)")
    p.add_argument("--device", default="auto", help="auto, cpu, cuda, cuda:N")
    p.add_argument("--threads", type=number(int, at_least=1), default=None, metavar="N",
                   help="torch threads (default: torch's)")


def endpoints(args: argparse.Namespace, listens_by_default: bool) -> Endpoints:
    """The :class:`Endpoints` the flags name (the default endpoint when none is given)."""
    listen, connect = tuple(args.listen), tuple(args.connect)
    if not (listen or connect or args.scout or args.zenoh_config):
        listen, connect = ((DEFAULT_ENDPOINT,), ()) if listens_by_default else ((), (DEFAULT_ENDPOINT,))
    return Endpoints(listen=listen, connect=connect, scout=args.scout, config_file=args.zenoh_config)


def check_start_at(value: str) -> None:
    """Refuse a ``--start-at`` that is none of its three forms (before any work)."""
    if value in ("now", "stdin"):
        return
    try:
        t = float(value)
    except ValueError:
        t = math.nan
    if not math.isfinite(t) or t <= 0:
        raise ConfigError(f"--start-at {value!r}: expected now, stdin or a Unix time in seconds")


def start_time(value: str) -> float:
    """The Unix time of schedule time 0 (see the module docstring); ``stdin`` blocks for the line."""
    if value == "now":
        return time.time()
    if value == "stdin":
        print("ready", flush=True)
        line = sys.stdin.readline()
        try:
            t = float(line.strip())
        except ValueError:
            t = math.nan
        if not math.isfinite(t) or t <= 0:
            raise ConfigError(f"--start-at stdin: expected a Unix time on standard input, got {line.strip()!r}")
        return t
    return float(value)


def set_threads(n: int | None) -> None:
    if n is not None:
        import torch

        torch.set_num_threads(n)
