"""Optimiser and learning-rate schedule (released values as defaults).

AdamW, lr 2e-4, weight decay 0.01, the backbone (pillar encoders and the shared 2-D trunk) at
0.1 x lr, gradient clipping at norm 35, cosine decay to ``min_lr_ratio`` x lr after a linear warm-up
of 500 iterations.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import torch

#: parameter-name patterns (regular expressions) of the encoder's fusion gates and side scale
#: (``OptimConfig.gate_lr_mult``; also among the trainer's ``FRESH_KEYS``)
GATE_KEYS = (r"\bcross_attn\.side_gate\.", r"\bcross_attn\.content_gate", r"\bcross_attn\.side_scale$")


@dataclass(frozen=True)
class OptimConfig:
    """Attributes:
    lr: peak learning rate. weight_decay: AdamW decoupled decay.
    backbone_lr_mult: factor for parameters whose name starts with one of ``backbone_prefixes``.
    gate_lr_mult: factor for the encoder's side-gate / content-gate / side-scale parameters (names matching one of
        ``GATE_KEYS``; 1: they stay in the default group). Zero-initialised gate logits move by about lr per
        step, so a 600-step fine-tune at 5e-5 leaves them within 0.01 of zero - the mean of the sides.
    grad_clip: max global gradient norm (0 disables). warmup_iters: linear warm-up length.
    warmup_ratio: lr factor at iteration 0. min_lr_ratio: final lr factor of the cosine.
    """

    lr: float = 2e-4
    weight_decay: float = 0.01
    backbone_lr_mult: float = 0.1
    backbone_prefixes: tuple[str, ...] = ("vehicle_pillars.", "infrastructure_pillars.", "trunk.")
    gate_lr_mult: float = 1.0
    grad_clip: float = 35.0
    warmup_iters: int = 500
    warmup_ratio: float = 1.0 / 3.0
    min_lr_ratio: float = 1e-3

    def __post_init__(self) -> None:
        from letvic.errors import ConfigError

        for name in ("lr", "weight_decay", "backbone_lr_mult", "gate_lr_mult", "grad_clip", "warmup_ratio",
                     "min_lr_ratio"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"optim.{name}: expected a finite number >= 0, got {value!r}")
        if self.warmup_iters < 0:
            raise ConfigError(f"optim.warmup_iters: expected an integer >= 0, got {self.warmup_iters!r}")


def build_optimizer(named_params: Iterable[tuple[str, torch.nn.Parameter]], cfg: OptimConfig) -> torch.optim.AdamW:
    """AdamW with parameter groups: the backbone (lr x backbone_lr_mult), with ``gate_lr_mult`` != 1 the fusion
    gates (lr x gate_lr_mult), and the rest.

    With every parameter on CPU or CUDA, PyTorch's fused AdamW (one kernel over all tensors; the same update to
    float rounding): the `small` tracking stage's step takes 1.50 ms instead of 9.62 on one CPU thread
    (``benchmarks/bench_train_ops.py``)."""
    backbone, gates, rest = [], [], []
    for name, p in named_params:
        if not p.requires_grad:
            continue
        if name.startswith(cfg.backbone_prefixes):
            backbone.append(p)
        elif cfg.gate_lr_mult != 1.0 and any(re.search(key, name) for key in GATE_KEYS):
            gates.append(p)
        else:
            rest.append(p)
    groups = [{"params": rest, "lr": cfg.lr, "name": "default"}]
    if backbone:
        groups.append({"params": backbone, "lr": cfg.lr * cfg.backbone_lr_mult, "name": "backbone"})
    if gates:
        groups.append({"params": gates, "lr": cfg.lr * cfg.gate_lr_mult, "name": "gates"})
    params = rest + backbone + gates
    fused = bool(params) and all(p.device.type in ("cpu", "cuda") and p.is_floating_point() for p in params)
    return torch.optim.AdamW(groups, lr=cfg.lr, weight_decay=cfg.weight_decay, fused=fused or None)


def keep_fused(optimizer: torch.optim.Optimizer, fused: list[bool | None]) -> None:
    """After ``optimizer.load_state_dict`` (which takes each group's settings from the saved state): the
    ``fused`` choice of the optimizer as built, so a run resumed from an older checkpoint stays fused."""
    for group, value in zip(optimizer.param_groups, fused):
        group["fused"] = value


def lr_factor(iteration: int, total_iters: int, cfg: OptimConfig) -> float:
    """Multiplier of each group's base lr at ``iteration`` (0-based) of ``total_iters``."""
    if cfg.warmup_iters > 0 and iteration < cfg.warmup_iters:
        return cfg.warmup_ratio + (1.0 - cfg.warmup_ratio) * iteration / cfg.warmup_iters
    span = max(1, total_iters - cfg.warmup_iters)
    progress = min(1.0, (iteration - cfg.warmup_iters) / span)
    return cfg.min_lr_ratio + (1.0 - cfg.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def build_scheduler(optimizer: torch.optim.Optimizer, total_iters: int | Callable[[], int],
                    cfg: OptimConfig) -> torch.optim.lr_scheduler.LambdaLR:
    """Per-iteration scheduler (call ``step()`` after each optimiser step).

    ``total_iters`` may be a callable read at every step, so that a run fitted to a time budget can
    shorten its horizon once it has measured its throughput.
    """
    horizon = total_iters if callable(total_iters) else (lambda: total_iters)
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda it: lr_factor(it, horizon(), cfg))
