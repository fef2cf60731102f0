"""What a run ran on, in words, for checkpoints and result tables."""

from __future__ import annotations

import platform
from pathlib import Path

import torch


def hardware_name(device: torch.device | str = "auto", world_size: int = 1) -> str:
    """"CPU <model> (<n> threads)" or "GPU <name>"; "N x ..." for a run over N processes."""
    from letvic.engine.distributed import pick_device

    dev = device if isinstance(device, torch.device) else pick_device(device)
    if dev.type == "cuda":
        name = f"GPU {torch.cuda.get_device_name(dev)}"
    else:
        model = platform.processor() or platform.machine()
        try:
            for line in Path("/proc/cpuinfo").read_text().splitlines():
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
        except OSError:
            pass
        name = f"CPU {model} ({torch.get_num_threads()} threads)"
    return f"{world_size} x {name}" if world_size > 1 else name
