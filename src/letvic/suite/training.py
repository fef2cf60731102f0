"""A model's checkpoint for the suite: the shipped one, a finished suite run, or trained now.

Order: ``entry.checkpoint`` (shipped, ``src/letvic/assets/models``) if it exists; else
``out/train/<name>/final.safetensors`` of an earlier suite run; else, with ``--train``, train it
with :func:`letvic.engine.trainer.train` under the per-model time budget into ``out/train/<name>/``
(resuming when that run folder holds a ``last`` checkpoint); else the model is "not available
(run with --train)" - a row in the tables, never a crash. The trained checkpoint is not copied into
the package: copy ``final.safetensors`` to ``<assets>/<name>.safetensors`` to ship it. Training
reads either data set (V2X-Seq-SPD, simulated or real, or a V2X-Sim 2.0 ``--sparse-data`` root).

An entry that runs another entry's weights (``ModelEntry.weights_of``: ``letvic_small_ab3dmot``
runs ``letvic_small``'s) resolves to that entry's checkpoint and run folder (``<name>`` above is
``entry.train_name``): ``--train`` trains the weights once, whichever of the two asks first.

What produced a checkpoint (steps, budget, training time, hardware) is read from its metadata (the
trainer's ``training`` record) and reported with every row.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from letvic.errors import LetvicError
from letvic.suite.cache import StageLog, file_sha256
from letvic.suite.config import DataKind, ModelEntry, SuiteConfig
from letvic.suite.datasets import SuiteDataset

NOT_AVAILABLE = "not available (run with --train)"


@dataclass(frozen=True)
class CheckpointInfo:
    """Where a model's weights are and what produced them.

    Attributes:
        path: the weights (None when not available). sha256: of that file ("" when none).
        source: "shipped", "trained" (a suite run folder) or "" (none).
        status: "" when available, else why not (shown in the tables).
        steps: optimiser steps from the checkpoint metadata, with those of the stages it was
            initialised from where recorded (``training.before``; None: unknown).
        budget_s: the run's time budget (seconds; 0: sized in steps; None: unknown).
        train_s: training wall time over all calls of the run and its earlier stages (seconds;
            None: unknown).
        hardware: what trained it ("" unknown).
        The last three come from the checkpoint's ``training`` metadata, which checkpoints written
        before the trainer recorded it lack.
    """

    path: Path | None
    sha256: str = ""
    source: str = ""
    status: str = ""
    steps: int | None = None
    budget_s: float | None = None
    train_s: float | None = None
    hardware: str = ""

    @property
    def available(self) -> bool:
        return self.path is not None and not self.status

    def to_json(self) -> dict:
        return {"path": str(self.path) if self.path else None, "sha256": self.sha256, "source": self.source,
                "status": self.status or "ok", "steps": self.steps, "budget_s": self.budget_s,
                "train_s": self.train_s, "hardware": self.hardware}


def checkpoint_metadata(path: Path) -> dict:
    """The letvic metadata of a safetensors checkpoint without reading its tensors ({} if unreadable:
    the loader reports it later)."""
    from letvic.engine.checkpoint import load_metadata
    from letvic.errors import DataFormatError

    try:
        return load_metadata(path)
    except DataFormatError:
        return {}


def _info(path: Path, source: str) -> CheckpointInfo:
    from letvic.engine.checkpoint import trained_totals

    meta = checkpoint_metadata(path)
    training = meta.get("training") or {}
    steps, seconds = trained_totals(meta)  # with the stages it was initialised from (init_from)
    budget = training.get("time_budget_s")
    return CheckpointInfo(path, file_sha256(path), source, "", steps, float(budget) if budget is not None else None,
                          seconds, str(training.get("hardware", "")))


def pipeline_missing() -> str:
    """"" when the tracking-by-detection pipeline (``letvic.baselines.pipeline``) imports, else the reason."""
    try:
        from letvic.baselines.pipeline import detect_and_track, load_detector  # noqa: F401
    except ImportError as exc:
        return f"not available (tracking-by-detection pipeline missing: {exc})"
    return ""


def resolve_checkpoint(entry: ModelEntry, cfg: SuiteConfig, datasets: dict[DataKind, SuiteDataset],
                       log: StageLog) -> CheckpointInfo:
    """The checkpoint of ``entry`` (see the module docstring); trains it when ``cfg.train`` asks."""
    if entry.kind.tracked_by_ab3dmot and (why := pipeline_missing()):
        return CheckpointInfo(None, status=why)
    if entry.checkpoint.is_file():
        return _info(entry.checkpoint, "shipped")
    name = entry.train_name  # the weights' own name: another entry's when it shares them
    run_dir = cfg.out / "train" / name
    final = run_dir / "final.safetensors"
    if final.is_file():
        log.cached("train", name if name == entry.name else f"{name} (for {entry.name})")
        return _info(final, "trained")
    if not cfg.train:
        return CheckpointInfo(None, status=NOT_AVAILABLE)
    data = datasets.get(entry.train_data)
    if data is None or not data.available:
        return CheckpointInfo(None, status=f"not available (no {entry.train_data.value} training data)")
    from letvic.engine.trainer import train

    try:
        tcfg = entry.train_config(cfg.train_overrides, 60.0 * cfg.budget_min, cfg.threads, cfg.device)
    except LetvicError as exc:
        return CheckpointInfo(None, status=f"not available (cannot configure training: {exc})")
    resume = (run_dir / "config.json").is_file() and (run_dir / "last.safetensors").is_file()
    start = time.perf_counter()
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        result = train(data.root, run_dir, tcfg, resume=resume, progress=cfg.progress)
    except LetvicError as exc:
        log.ran("train", f"{name} failed: {exc}", start)
        return CheckpointInfo(None, status=f"not available (training failed: {exc})")
    log.ran("train", f"{name} ({'resumed, ' if resume else ''}{result.steps} steps)", start)
    if not result.final_weights.is_file():
        return CheckpointInfo(None, status=f"not available (training stopped at step {result.steps}; "
                                            "re-run with --train to resume)")
    return _info(result.final_weights, "trained")
