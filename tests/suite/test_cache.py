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


# ---------------------------------------------------------------------------------------------- issue 18

def test_read_cached_trusts_only_what_parse_accepts(tmp_path, caplog):
    import pytest

    from letvic.suite.cache import CacheEntryError, entry_number, entry_object, read_cached

    def parse(obj):
        return entry_number(entry_object(obj, ("n",)), "n", integer=True, at_least=0)

    log = StageLog(quiet=True)
    path = tmp_path / "x.json"
    assert read_cached(path, "s", log, parse) is None and log.invalid == []  # missing: not counted
    path.write_text('{"n": 3}')
    assert read_cached(path, "s", log, parse) == 3 and log.invalid == []
    bad = ['{"n": -1}', '{"n": 2.5}', '{"n": true}', '{"n": NaN}', '{"m": 1}', '[3]', '{"n": 3', "[" * 50_000]
    with caplog.at_level("WARNING", logger="letvic.suite"):
        for text in bad:
            path.write_text(text)
            assert read_cached(path, "s", log, parse) is None
        path.write_bytes(b"\xff\xfe")
        assert read_cached(path, "s", log, parse) is None
    assert len(log.invalid) == len(bad) + 1 and all(e.path == path and e.stage == "s" for e in log.invalid)
    assert "'n'" in log.invalid[0].why and "RecursionError" in log.invalid[7].why
    assert len([r for r in caplog.records if "re-computing" in r.getMessage()]) == 1  # logged once per file
    with pytest.raises(CacheEntryError, match="missing 'a', 'b'"):
        entry_object({}, ("a", "b"))


def test_an_unreadable_key_file_is_counted_when_a_log_is_given(tmp_path):
    folder = tmp_path / "stage"
    mark_done(folder, "track", "k")
    log = StageLog(quiet=True)
    assert is_fresh(folder, "track", "other", log) is False and log.invalid == []  # stale: not an error
    for text in ("{not json", '{"key": 5}', "[" * 50_000):
        key_path(folder, "track").write_text(text)
        assert is_fresh(folder, "track", "k", log) is False
    assert len(log.invalid) == 3 and all(e.path == key_path(folder, "track") for e in log.invalid)
    assert is_fresh(folder, "track", "k") is False  # without a log: the same answer, not counted
    assert len(log.invalid) == 3
