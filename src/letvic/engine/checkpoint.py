"""Checkpoints: weights in safetensors (cannot run code when loaded), training state beside them.

A checkpoint is a folder-free pair of files written atomically (temporary file + ``os.replace``):

- ``NAME.safetensors``: the model's state dict plus a JSON metadata string (config, step, metrics).
- ``NAME.state.pt`` (optional, training only): optimiser, scheduler, RNG states and data position,
  loaded with ``torch.load(weights_only=True)`` so it cannot execute code either.

Reading validates: a floating-point tensor holding NaN or inf is refused naming the file and the
tensor (a diverged or corrupted checkpoint would otherwise track nothing, silently), and
:func:`check_state_dict` names a missing, unexpected or mis-shaped tensor before a model loads it.
Every error is a one-line :class:`~letvic.errors.DataFormatError` naming the file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from letvic.errors import DataFormatError


def _atomic_write(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file ordinary permissions
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_weights(path: str | Path, state_dict: dict[str, torch.Tensor], metadata: dict[str, Any]) -> None:
    """Write ``state_dict`` (tensors moved to CPU, made contiguous) and JSON ``metadata`` atomically."""
    path = Path(path)
    tensors = {k: v.detach().to("cpu").contiguous() for k, v in state_dict.items()}
    _atomic_write(path, lambda tmp: save_file(tensors, tmp, metadata={"letvic": json.dumps(metadata)}))


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0][:200] if lines else ''}"


def _check_finite(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    for name, tensor in tensors.items():
        if (tensor.is_floating_point() or tensor.is_complex()) and not bool(torch.isfinite(tensor).all()):
            bad = int((~torch.isfinite(tensor)).sum())
            raise DataFormatError(path, f"tensor holds {bad} NaN / inf value(s) of {tensor.numel()} "
                                  "(diverged or corrupted weights)", field=name)


def _read(path: str | Path, with_tensors: bool) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(path, "checkpoint file not found")
    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            raw = (f.metadata() or {}).get("letvic")
            tensors = {k: f.get_tensor(k) for k in f.keys()} if with_tensors else {}
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise DataFormatError(path, f"not a readable safetensors checkpoint ({_first_line(exc)})") from None
    if raw is None:
        raise DataFormatError(path, "no letvic metadata in the checkpoint", field="metadata.letvic")
    try:
        metadata = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise DataFormatError(path, f"metadata is not valid JSON ({exc})", field="metadata.letvic") from None
    except RecursionError:
        raise DataFormatError(path, "metadata JSON is nested too deeply", field="metadata.letvic") from None
    if not isinstance(metadata, dict):
        raise DataFormatError(path, f"metadata must be a JSON object, got {type(metadata).__name__}",
                              field="metadata.letvic")
    _check_finite(path, tensors)
    return tensors, metadata


def check_state_dict(path: str | Path, tensors: dict[str, torch.Tensor], model: torch.nn.Module) -> None:
    """Refuse weights that do not fit ``model``: a missing, unexpected or mis-shaped tensor.

    Raises:
        DataFormatError: naming the file and the (first) tensor at fault, with the shapes.
    """
    own = model.state_dict()
    missing = [k for k in own if k not in tensors]
    if missing:
        more = f" and {len(missing) - 1} more" if len(missing) > 1 else ""
        raise DataFormatError(path, f"tensor missing from the checkpoint{more} (the model configuration in its "
                              "metadata needs it)", field=missing[0])
    unexpected = [k for k in tensors if k not in own]
    if unexpected:
        more = f" and {len(unexpected) - 1} more" if len(unexpected) > 1 else ""
        raise DataFormatError(path, f"tensor the model does not have{more}", field=unexpected[0])
    for name, value in own.items():
        if tuple(tensors[name].shape) != tuple(value.shape):
            raise DataFormatError(path, f"tensor has shape {tuple(tensors[name].shape)}, the model's is "
                                  f"{tuple(value.shape)}", field=name)


def load_weights(path: str | Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Read a weights file written by :func:`save_weights`: (state dict on CPU, metadata).

    Raises:
        DataFormatError: if the file is missing, not a safetensors file, lacks letvic metadata, or a
            floating-point tensor holds NaN / inf (the tensor is named).
    """
    return _read(path, with_tensors=True)


def load_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata of a weights file written by :func:`save_weights`, without reading its tensors.

    Raises:
        DataFormatError: as :func:`load_weights`.
    """
    return _read(path, with_tensors=False)[1]


def trained_totals(metadata: dict[str, Any]) -> tuple[int | None, float | None]:
    """(optimiser steps, training wall seconds) behind a checkpoint, over the stages it was initialised
    from too (the trainer's ``training.before``); each None where its metadata does not say."""
    training = metadata.get("training") or {}
    before = training.get("before") or {}
    step, seconds = metadata.get("step"), training.get("seconds")
    return (None if step is None else int(step) + int(before.get("steps", 0)),
            None if seconds is None else round(float(seconds) + float(before.get("seconds", 0.0)), 1))


def earlier_stages(init_metadata: dict[str, Any] | None) -> dict[str, Any]:
    """What trained the weights a run starts from (its ``init_from`` checkpoint's metadata, over that
    checkpoint's own earlier stages too): ``{"steps", "seconds"}``, recorded as ``training.before``;
    {} without metadata or when it does not say."""
    steps, seconds = trained_totals(init_metadata or {})
    return {} if steps is None or seconds is None else {"steps": steps, "seconds": round(seconds, 1)}


def init_from_name(path: str | Path) -> str:
    """How a checkpoint records the one it started from: run folder and file name, not the local path
    (``"letvic_small/final.safetensors"``)."""
    return "/".join(Path(path).parts[-2:])


def record_earlier_stages(path: str | Path, init_from: str | Path, out: str | Path | None = None) -> dict[str, Any]:
    """Record in checkpoint ``path`` (written to ``out``, default in place) that its run started from the
    weights of ``init_from``: ``training.before`` and ``training.init_from`` as the trainer writes them
    today, for a checkpoint trained before it did. The tensors are copied unchanged. Returns the new
    metadata.

    Raises:
        DataFormatError: a file is missing or unreadable, ``path`` has no ``training`` record, or it
            already records different earlier stages (recording twice would count them twice).
    """
    path = Path(path)
    tensors, metadata = load_weights(path)
    init_metadata = load_metadata(init_from)
    training = metadata.get("training")
    if not isinstance(training, dict):
        raise DataFormatError(path, "no training record to add the earlier stages to", field="metadata.letvic.training")
    before = earlier_stages(init_metadata)
    if not before:
        raise DataFormatError(Path(init_from), "its metadata does not say how many steps and seconds trained it",
                              field="metadata.letvic.step / training.seconds")
    if training.get("before") and training["before"] != before:
        raise DataFormatError(path, f"already records earlier stages {training['before']} (not {before})",
                              field="metadata.letvic.training.before")
    metadata = metadata | {"training": training | {"before": before, "init_from": init_from_name(init_from)}}
    save_weights(out if out is not None else path, tensors, metadata)
    return metadata


def save_checkpoint_pair(weights: str | Path, state_dict: dict[str, torch.Tensor], metadata: dict[str, Any],
                         state_path: str | Path, state: dict[str, Any]) -> None:
    """Write a weights file and its training state as a pair: both to temporaries first, then renamed one
    right after the other, so a run killed while writing keeps the previous consistent pair (the
    resume check of ``letvic.engine.trainer`` names the one-in-a-million kill between the renames)."""
    from letvic.outputs import write_together

    weights, state_path = Path(weights), Path(state_path)
    tensors = {k: v.detach().to("cpu").contiguous() for k, v in state_dict.items()}
    weights.parent.mkdir(parents=True, exist_ok=True)
    write_together([(state_path, lambda tmp: torch.save(state, tmp)),
                    (weights, lambda tmp: save_file(tensors, tmp, metadata={"letvic": json.dumps(metadata)}))])


def save_training_state(path: str | Path, state: dict[str, Any]) -> None:
    """Atomically write optimiser / scheduler / RNG / data-position state (tensors and plain Python only)."""
    _atomic_write(Path(path), lambda tmp: torch.save(state, tmp))


def load_training_state(path: str | Path) -> dict[str, Any]:
    """Read a training state with ``weights_only=True`` (no code execution)."""
    path = Path(path)
    if not path.is_file():
        raise DataFormatError(path, "training state file not found")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt / unsafe pickles
        raise DataFormatError(path, f"unreadable training state ({_first_line(exc)})") from None
