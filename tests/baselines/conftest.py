"""Fixtures shared by the baseline detectors' tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest
import torch


def _overfit(make_model: Callable[[], torch.nn.Module], frame, steps: int, lr: float = 1e-2) -> list[float]:
    """Train ``make_model()`` (built after seeding torch with 0) on one frame for ``steps`` AdamW steps; the
    total loss of each step."""
    torch.manual_seed(0)
    model = make_model()
    optimizer = torch.optim.AdamW(model.parameters(), lr=lr)
    losses = []
    for _ in range(steps):
        model.train()
        loss = model.loss(frame).total
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    return losses


@pytest.fixture
def overfit() -> Callable[..., list[float]]:
    """``overfit(make_model, frame, steps, lr=1e-2) -> losses``: a one-frame overfit run."""
    return _overfit
