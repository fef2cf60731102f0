"""Distributed execution picked up from torchrun's environment (RANK, WORLD_SIZE, LOCAL_RANK, MASTER_*).

``letvic train`` runs unchanged under ``torchrun --nproc_per_node N [--nnodes M ...]``: gloo on CPU,
NCCL on CUDA. Without those variables everything runs as a single process and the helpers below are
no-ops, so library code can call them unconditionally.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    """Where this process stands: global rank, world size, local rank and its device."""

    rank: int
    world_size: int
    local_rank: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        """Only rank 0 writes logs, checkpoints and results."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def pick_device(requested: str | None = None, local_rank: int = 0, flag: str = "--device") -> torch.device:
    """The device to run on: ``requested`` ("cpu", "cuda", "cuda:1") or CUDA when available, else CPU.

    Raises:
        ConfigError: (a ``ValueError``) naming ``flag`` (``--device``), for a name torch does not know ("gpu0"), a
            device type other than cpu / cuda, CUDA when it is not available, or a CUDA index beyond
            the GPUs present.
    """
    from letvic.errors import ConfigError

    if requested is None or requested == "auto":
        return torch.device(f"cuda:{local_rank}") if torch.cuda.is_available() else torch.device("cpu")
    try:
        device = torch.device(requested)
    except (RuntimeError, ValueError, TypeError):
        raise ConfigError(f"{flag} {requested!r}: not a device name; expected auto, cpu, cuda or cuda:N") from None
    if device.type not in ("cpu", "cuda"):
        raise ConfigError(f"{flag} {requested!r}: letvic runs on cpu or cuda; expected auto, cpu, cuda or cuda:N")
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"{flag} {requested!r}: device {requested!r} requested but CUDA is not available "
                          "(use --device cpu or auto)")
    if device.type == "cuda" and device.index is None:
        device = torch.device(f"cuda:{local_rank}")
    if device.type == "cuda" and device.index >= torch.cuda.device_count():
        raise ConfigError(f"{flag} {requested!r}: this machine has {torch.cuda.device_count()} CUDA device(s) "
                          f"(cuda:0 to cuda:{torch.cuda.device_count() - 1})")
    return device


def init_distributed(requested_device: str | None = None, flag: str = "--device") -> DistInfo:
    """Initialise the default process group when launched by torchrun; otherwise a single process.

    The backend follows the device: NCCL for CUDA, gloo for CPU.
    """
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = pick_device(requested_device, local_rank, flag)
    if world_size > 1 and not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return DistInfo(rank=rank, world_size=world_size, local_rank=local_rank, device=device)


def shutdown_distributed() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def world_size() -> int:
    return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


def all_reduce_mean(value: torch.Tensor) -> torch.Tensor:
    """Mean of ``value`` over all processes (a copy; the input is unchanged). Identity when single-process."""
    if world_size() == 1:
        return value
    out = value.detach().clone()
    dist.all_reduce(out, op=dist.ReduceOp.SUM)
    return out / world_size()


def all_reduce_sum(value: torch.Tensor) -> torch.Tensor:
    """Sum of ``value`` over all processes (a copy). Identity when single-process."""
    if world_size() == 1:
        return value
    out = value.detach().clone()
    dist.all_reduce(out, op=dist.ReduceOp.SUM)
    return out


def broadcast_int(value: int) -> int:
    """Rank 0's ``value`` on every process (identity when single-process)."""
    if world_size() == 1:
        return value
    t = torch.tensor([value], dtype=torch.long)
    dist.broadcast(t, src=0)
    return int(t.item())
