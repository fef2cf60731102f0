"""Stage caching: each stage's output folder holds a small key file, the hash of what determines it.

A stage (simulate, train, track, evaluate, cost, visual) is skipped when the key file in its output
folder holds the key it would write now. The key is the SHA-256 of a canonical JSON of the inputs
(checkpoint sha256, data root + its own key, split, latency, ...) and the stage's ``version``, which is
bumped when a stage's code changes what it writes. The key file is written last, after the outputs,
so an interrupted stage re-runs.

:class:`StageLog` prints one line per stage ("cached" / "ran in N s") and keeps the records, so a
caller (and the tests) can see which stages ran.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

KEY_SUFFIX = ".key.json"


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


def is_fresh(folder: str | Path, stage: str, key: str) -> bool:
    """True when ``folder`` holds the key file of ``stage`` with exactly ``key``."""
    path = key_path(folder, stage)
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("key") == key
    except (OSError, ValueError, AttributeError):
        return False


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


@dataclass
class StageLog:
    """The one-line log of every stage (printed unless ``quiet``) and its records."""

    quiet: bool = False
    records: list[StageRecord] = field(default_factory=list)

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
