"""The vehicle's guard: each rejection reason (forged, replayed, stale, malformed, oversized, incompatible) is
counted, reordered new messages pass, a restarted sender is accepted, nothing raises."""

import os

import numpy as np
import torch

from letvic.runtime.guard import GuardConfig, MessageGuard
from letvic.runtime.keys import SIGNATURE_BYTES, SigningKey
from letvic.runtime.message import Rejection, SequenceCounter, encode

from .test_message import MODEL, features

NOW = 1_700_000_000 * 10**9


def make(n=5, key=None, seq0=100, sent=NOW):
    key = key or SigningKey.generate()
    return key, [encode(features(seed=i), key, seq0 + i, MODEL, sent_ns=sent) for i in range(n)]


def counts(guard):
    return {r.value: n for r, n in guard.rejected.items() if n}


def test_trusted_fresh_new_messages_are_accepted_in_any_order():
    key, msgs = make()
    guard = MessageGuard([key.trusted()], MODEL, [(4, 8, 8), (4, 4, 4)])
    for data in [msgs[0], msgs[3], msgs[1], msgs[4], msgs[2]]:  # reordered by the network
        assert guard.admit(data, NOW + 10**8) is not None
    assert guard.accepted == 5 and counts(guard) == {}


def test_forged_messages():
    key, msgs = make(2)
    other, foreign = make(1)
    guard = MessageGuard([key.trusted()], MODEL)
    assert guard.admit(foreign[0], NOW) is None  # signed by a key the vehicle was not given
    tampered = bytearray(msgs[0])
    tampered[-SIGNATURE_BYTES - 5] ^= 1  # a payload byte changed after signing
    assert guard.admit(bytes(tampered), NOW) is None
    bad_signature = msgs[1][:-1] + bytes([msgs[1][-1] ^ 1])
    assert guard.admit(bad_signature, NOW) is None
    assert counts(guard) == {"forged": 3}
    assert guard.admit(msgs[0], NOW) is not None  # the genuine one still passes


def test_replayed_and_duplicated_messages():
    key, msgs = make(3)
    guard = MessageGuard([key.trusted()], MODEL, config=GuardConfig(replay_memory=2))
    assert all(guard.admit(m, NOW) is not None for m in msgs)
    assert guard.admit(msgs[2], NOW) is None  # a duplicate within the memory
    assert guard.admit(msgs[0], NOW) is None  # older than the memory of 2 numbers
    assert counts(guard) == {"replayed": 2}


def test_stale_messages_outside_the_time_window():
    key, msgs = make(2)
    guard = MessageGuard([key.trusted()], MODEL, config=GuardConfig(window_s=1.0))
    assert guard.admit(msgs[0], NOW + 3 * 10**9) is None  # replayed much later
    assert guard.admit(msgs[1], NOW - 3 * 10**9) is None  # from the future
    assert counts(guard) == {"stale": 2}
    assert guard.admit(msgs[1], NOW + 9 * 10**8) is not None


def test_malformed_and_oversized_messages():
    key, msgs = make(1)
    guard = MessageGuard([key.trusted()], MODEL, config=GuardConfig(max_bytes=len(msgs[0])))
    for bad in (msgs[0][:-10], msgs[0][:50], b"", os.urandom(500)):
        assert guard.admit(bad, NOW) is None
    assert guard.admit(msgs[0] + b"\0", NOW) is None
    f = features()
    f.levels[1][0, 0, 0, 0] = float("nan")
    assert guard.admit(encode(f, key, 5, MODEL, sent_ns=NOW, check_finite=False), NOW) is None  # signed, not finite
    assert counts(guard) == {"malformed": 5, "oversized": 1}
    assert guard.admit(msgs[0], NOW) is not None


def test_incompatible_models():
    key = SigningKey.generate()
    guard = MessageGuard([key.trusted()], MODEL, [(4, 8, 8), (4, 4, 4)])
    assert guard.admit(encode(features(), key, 1, b"N" * 8, sent_ns=NOW), NOW) is None
    assert guard.admit(encode(features(channels=3), key, 2, MODEL, sent_ns=NOW), NOW) is None
    assert guard.admit(encode(features(shapes=((8, 8),)), key, 3, MODEL, sent_ns=NOW), NOW) is None
    assert counts(guard) == {"incompatible": 3}
    assert "model expects" in guard.last_rejection.detail


def test_a_restarted_sender_is_accepted_and_two_keys_are_tracked_apart():
    a, b = SigningKey.generate(), SigningKey.generate()
    guard = MessageGuard([a.trusted(), b.trusted()], MODEL)
    first, restarted = SequenceCounter(), SequenceCounter()
    seq = [first.next() for _ in range(3)]
    for s in seq:
        assert guard.admit(encode(features(), a, s, MODEL, sent_ns=NOW), NOW)
    assert guard.admit(encode(features(), a, restarted.next(), MODEL, sent_ns=NOW), NOW)
    assert guard.admit(encode(features(), b, seq[0], MODEL, sent_ns=NOW), NOW)  # same number, other key
    assert guard.accepted == 5 and counts(guard) == {}


def test_random_bytes_never_raise():
    key, _ = make(0)
    guard = MessageGuard([key.trusted()], MODEL)
    rng = np.random.default_rng(0)
    _, msgs = make(1, key)
    for i in range(300):
        data = bytearray(msgs[0])
        for j in rng.integers(0, len(data), size=int(rng.integers(1, 4))):
            data[j] = int(rng.integers(0, 256))
        cut = int(rng.integers(0, len(data) + 1)) if i % 3 == 0 else len(data)
        guard.admit(bytes(data[:cut]), NOW)
    assert guard.received == 300
    assert torch.tensor(list(guard.rejected.values())).sum() + guard.accepted == 300
