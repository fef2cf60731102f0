"""Zenoh endpoints from the flags, the receive inbox, and a publisher / subscriber pair on loopback."""

import argparse
import json
import time

import pytest

from letvic.errors import ConfigError
from letvic.runtime.options import endpoints
from letvic.runtime.transport import DEFAULT_ENDPOINT, Endpoints, Inbox, Publisher, Subscriber, open_session

from .loopback import free_port


def flags(**kw):
    base = dict(listen=[], connect=[], scout=False, zenoh_config=None)
    return argparse.Namespace(**(base | kw))


def test_with_no_flag_the_vehicle_listens_and_the_roadside_connects_on_this_machine():
    assert endpoints(flags(), listens_by_default=True) == Endpoints(listen=(DEFAULT_ENDPOINT,))
    assert endpoints(flags(), listens_by_default=False) == Endpoints(connect=(DEFAULT_ENDPOINT,))
    given = endpoints(flags(connect=["tcp/10.0.0.1:7447"]), listens_by_default=True)
    assert given == Endpoints(connect=("tcp/10.0.0.1:7447",))


def test_the_config_has_peer_mode_no_scouting_and_the_endpoints():
    config = Endpoints(listen=("tcp/127.0.0.1:7000",), connect=("tcp/127.0.0.1:7001",)).zenoh_config()
    assert json.loads(config.get_json("mode")) == "peer"
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7000"]
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7001"]


def test_a_config_file_is_the_base(tmp_path):
    path = tmp_path / "z.json5"
    path.write_text('{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:7002"] } }')
    config = Endpoints(config_file=str(path)).zenoh_config()
    assert json.loads(config.get_json("mode")) == "client"
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7002"]
    path.write_text("{ not json5")
    with pytest.raises(ConfigError, match="--zenoh-config"):
        Endpoints(config_file=str(path)).zenoh_config()


def test_bad_endpoints_are_named():
    with pytest.raises(ConfigError, match="--listen"):
        Endpoints(listen=("bogus",)).zenoh_config()
    with pytest.raises(ConfigError, match="--listen tcp/999.1.1.1:7"):
        open_session(Endpoints(listen=("tcp/999.1.1.1:7",)))


def test_the_inbox_bounds_size_and_count():
    inbox = Inbox(max_bytes=10, capacity=2)
    for data in (b"a", b"b", b"c", b"x" * 11):
        inbox.push(data, received_ns=1)
    assert [d for _, d in inbox.drain()] == [b"b", b"c"] and inbox.drain() == []
    assert inbox.overflowed == 1 and inbox.take_oversized() == 1 and inbox.take_oversized() == 0


def test_messages_cross_loopback_in_order():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    vehicle = open_session(Endpoints(listen=(endpoint,)))
    roadside = open_session(Endpoints(connect=(endpoint,)))
    try:
        inbox = Inbox(1 << 22)
        Subscriber(vehicle, inbox)
        publisher = Publisher(roadside)
        assert publisher.wait_matched(10)
        payloads = [bytes([i]) * 300_000 for i in range(5)]
        for p in payloads:
            publisher.send(p)
        got, end = [], time.monotonic() + 10
        while len(got) < 5 and time.monotonic() < end:
            got += [d for _, d in inbox.drain()]
            time.sleep(0.02)
        assert got == payloads
    finally:
        roadside.close()
        vehicle.close()
