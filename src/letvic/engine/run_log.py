"""Training logs of a run folder: a JSONL file (one JSON object per record) and TensorBoard events.

Only the main process (rank 0) should construct a writing logger; other ranks pass ``enabled=False``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any


class RunLog:
    """Append-only metrics log: ``RUN/log.jsonl`` plus TensorBoard scalars under ``RUN/tensorboard``.

    Args:
        run_dir: the run folder (created).
        enabled: False makes every call a no-op (non-main ranks).
        tensorboard: also write TensorBoard event files.
    """

    def __init__(self, run_dir: str | Path, enabled: bool = True, tensorboard: bool = True) -> None:
        self.enabled = enabled
        self.run_dir = Path(run_dir)
        self._tb = None
        self._file = None
        if not enabled:
            return
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._file = open(self.run_dir / "log.jsonl", "a", encoding="utf-8")
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(log_dir=str(self.run_dir / "tensorboard"))

    def log(self, step: int, kind: str, values: dict[str, float], **extra: Any) -> None:
        """Record scalar ``values`` of ``kind`` ("train", "val", ...) at optimiser step ``step``."""
        if not self.enabled:
            return
        record = {"time": time.time(), "step": step, "kind": kind, **{k: float(v) for k, v in values.items()}, **extra}
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        if self._tb is not None:
            for k, v in values.items():
                self._tb.add_scalar(f"{kind}/{k}", float(v), step)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._tb is not None:
            self._tb.close()
            self._tb = None

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_log(path: str | Path) -> list[dict[str, Any]]:
    """All records of a ``log.jsonl`` (a truncated last line, from a killed run, is skipped)."""
    records = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records
