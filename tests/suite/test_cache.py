"""Stage keys: canonical (order-free), sensitive to every part, and the key file round trip."""

from __future__ import annotations

from pathlib import Path

from letvic.suite.cache import StageLog, file_sha256, is_fresh, key_path, mark_done, stage_key


def test_key_is_canonical_and_changes_with_every_part():
    base = dict(checkpoint="ab" * 32, data="k1", split="val", latency_ms=100)
    key = stage_key("track", 1, **base)
    assert key == stage_key("track", 1, **dict(reversed(list(base.items()))))
    assert len(key) == 64
    variants = [stage_key("track", 2, **base), stage_key("evaluate", 1, **base)]
    for name, value in (("checkpoint", "cd" * 32), ("data", "k2"), ("split", "test"), ("latency_ms", 200)):
        variants.append(stage_key("track", 1, **(base | {name: value})))
    assert len(set(variants + [key])) == len(variants) + 1
    assert stage_key("x", 1, root=Path("/a/b")) == stage_key("x", 1, root="/a/b")  # paths as strings


def test_key_file_round_trip_and_damage(tmp_path):
    folder = tmp_path / "stage"
    assert not is_fresh(folder, "track", "k")  # nothing there
    mark_done(folder, "track", "k", latency_ms=100)
    assert is_fresh(folder, "track", "k")
    assert not is_fresh(folder, "track", "other") and not is_fresh(folder, "evaluate", "k")
    key_path(folder, "track").write_text("{not json")
    assert not is_fresh(folder, "track", "k")
    key_path(folder, "track").write_text("[1, 2]")
    assert not is_fresh(folder, "track", "k")


def test_file_sha256_changes_with_content(tmp_path):
    p = tmp_path / "w.bin"
    p.write_bytes(b"abc")
    a = file_sha256(p)
    assert a == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"  # SHA-256("abc")
    p.write_bytes(b"abd")
    assert file_sha256(p) != a


def test_stage_log_records_and_lines():
    log = StageLog(quiet=True)
    log.cached("track", "m @ 0 ms")
    import time

    log.ran("evaluate", "m @ 0 ms", time.perf_counter() - 2.0)
    assert [r.cached for r in log.records] == [True, False]
    assert log.records[0].line() == "[track] m @ 0 ms: cached"
    assert log.records[1].line().startswith("[evaluate] m @ 0 ms: ran in 2.")
    assert log.ran_stages() == [log.records[1]]
