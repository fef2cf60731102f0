"""Stage caching: each stage's output folder holds a small key file, the hash of what determines it.

A stage (simulate, train, track, evaluate, cost, visual) is skipped when the key file in its output
folder holds the key it would write now. The key is the SHA-256 of a canonical JSON of the inputs
(checkpoint sha256, data root + its own key, split, latency, ...) and the stage's ``version``, which is
bumped when a stage's code changes what it writes. The key file is written last, after the outputs,
so an interrupted stage re-runs.

A cached output is read back through :func:`read_cached`, which checks it field by field (a stage's
``parse`` function): a file that is unreadable, not JSON, or holds a value this stage never writes (a
hand edit, a corrupt disk) is not trusted - it is logged once (``letvic.suite`` logger, naming the
file and what is wrong), counted in :attr:`StageLog.invalid`, and the stage re-computes its output
(the better fallback for a cache than an error: the inputs are all there). A key file that cannot be
read is counted the same way.

:class:`StageLog` prints one line per stage ("cached" / "ran in N s") and keeps the records, so a
caller (and the tests) can see which stages ran.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

KEY_SUFFIX = ".key.json"

logger = logging.getLogger("letvic.suite")

T = TypeVar("T")


class CacheEntryError(ValueError):
    """A cached stage output holds something its stage never writes (the message says what)."""


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def stage_key(stage: str, version: int, **parts: Any) -> str:
    """Hex SHA-256 of ``{"stage", "version", **parts}`` as canonical JSON (paths as strings).

    Equal inputs give equal keys whatever the keyword order; any changed part changes the key.
    """
    payload = {"stage": stage, "version": int(version), **parts}
    text = json.dumps(payload, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def key_path(folder: str | Path, stage: str) -> Path:
    return Path(folder) / f"{stage}{KEY_SUFFIX}"


def is_fresh(folder: str | Path, stage: str, key: str, log: StageLog | None = None) -> bool:
    """True when ``folder`` holds the key file of ``stage`` with exactly ``key``. A key file that exists but
    cannot be read as ``{"key": "..."}`` is False too, and counted in ``log.invalid`` when a log is given."""
    path = key_path(folder, stage)
    if not path.is_file():
        return False
    try:
        obj = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(obj, dict) or not isinstance(obj.get("key"), str):
            raise CacheEntryError('expected {"key": "<sha256>", ...}')
    except (OSError, ValueError, RecursionError) as exc:
        if log is not None:
            log.invalid_entry(stage, path, exc)
        return False
    return obj["key"] == key


def read_cached(path: str | Path, stage: str, log: StageLog, parse: Callable[[Any], T]) -> T | None:
    """``parse(content)`` of the cached JSON output ``path`` of ``stage``, or None when the stage must
    re-compute it: the file is missing (not counted), or it cannot be read, is not UTF-8 JSON, or
    ``parse`` refuses it by raising ``ValueError`` (:class:`CacheEntryError`) - counted in
    ``log.invalid`` and logged naming the file and why."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        return parse(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, RecursionError) as exc:
        log.invalid_entry(stage, path, exc)
        return None


def entry_object(obj: Any, keys: tuple[str, ...] = ()) -> dict:
    """``obj`` as a JSON object holding ``keys`` (a :class:`CacheEntryError` otherwise)."""
    if not isinstance(obj, dict):
        raise CacheEntryError(f"expected a JSON object, got {type(obj).__name__}")
    missing = [k for k in keys if k not in obj]
    if missing:
        raise CacheEntryError(f"missing {', '.join(repr(k) for k in missing)}")
    return obj


def entry_number(obj: dict, name: str, *, integer: bool = False, at_least: float | None = None,
                 at_most: float | None = None, optional: bool = False) -> float | int | None:
    """The number ``obj[name]``: finite, an integer where asked, within the bounds; None only when
    ``optional`` (and missing or null). Raises :class:`CacheEntryError` naming the field."""
    value = obj.get(name)
    if value is None and optional:
        return None
    kinds = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds) or not math.isfinite(value) or (
            at_least is not None and value < at_least) or (at_most is not None and value > at_most):
        bounds = "".join([f" >= {at_least:g}" if at_least is not None else "",
                          f" <= {at_most:g}" if at_most is not None else ""])
        raise CacheEntryError(f"{name!r}: expected {'an integer' if integer else 'a finite number'}{bounds}, "
                              f"got {value!r}")
    return value


def entry_text(obj: dict, name: str, optional: bool = False) -> str | None:
    """The string ``obj[name]`` (None only when ``optional`` and missing or null)."""
    value = obj.get(name)
    if value is None and optional:
        return None
    if not isinstance(value, str):
        raise CacheEntryError(f"{name!r}: expected a string, got {value!r}")
    return value


def mark_done(folder: str | Path, stage: str, key: str, **described: Any) -> Path:
    """Write the key file of ``stage`` (atomically), with ``described`` inputs for humans."""
    path = key_path(folder, stage)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps({"key": key, "inputs": described}, indent=2, sort_keys=True, default=str))
    os.replace(tmp, path)
    return path


@dataclass(frozen=True)
class StageRecord:
    """One stage execution: its stage name, what it processed, whether it was cached, its wall time (s)."""

    stage: str
    what: str
    cached: bool
    seconds: float = 0.0

    def line(self) -> str:
        return f"[{self.stage}] {self.what}: " + ("cached" if self.cached else f"ran in {self.seconds:.1f} s")


@dataclass(frozen=True)
class InvalidEntry:
    """A cached output (or key file) that was not trusted: its stage re-computed it.

    Attributes:
        stage: the stage. path: the file. why: what was wrong with it (one line).
    """

    stage: str
    path: Path
    why: str

    def line(self) -> str:
        return f"[{self.stage}] {self.path}: not a valid cached output ({self.why}); re-computing it"


@dataclass
class StageLog:
    """The one-line log of every stage (printed unless ``quiet``) and its records; ``invalid`` lists the
    cached outputs that were not trusted and re-computed (:func:`read_cached`)."""

    quiet: bool = False
    records: list[StageRecord] = field(default_factory=list)
    invalid: list[InvalidEntry] = field(default_factory=list)

    def invalid_entry(self, stage: str, path: str | Path, why: BaseException | str) -> InvalidEntry:
        """Count and log (once per file) a cached output that its stage will re-compute."""
        if isinstance(why, CacheEntryError) or not isinstance(why, BaseException):
            text = str(why)
        else:
            text = f"{type(why).__name__}: {why}"
        entry = InvalidEntry(stage, Path(path), " ".join(text.split())[:300])
        if all(e.path != entry.path for e in self.invalid):
            logger.warning("%s", entry.line())
        self.invalid.append(entry)
        return entry

    def add(self, record: StageRecord) -> StageRecord:
        self.records.append(record)
        if not self.quiet:
            from tqdm.auto import tqdm

            tqdm.write(record.line())
        return record

    def cached(self, stage: str, what: str) -> StageRecord:
        return self.add(StageRecord(stage, what, True))

    def ran(self, stage: str, what: str, started: float) -> StageRecord:
        """Record a stage that ran since ``started`` (a ``time.perf_counter()`` value)."""
        return self.add(StageRecord(stage, what, False, time.perf_counter() - started))

    def ran_stages(self) -> list[StageRecord]:
        return [r for r in self.records if not r.cached]
