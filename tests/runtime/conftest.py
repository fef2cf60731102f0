"""Shared fixtures of the runtime tests: a tiny model that reports every query, its checkpoint, the fixture root."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
import torch

from letvic.engine.checkpoint import save_weights
from letvic.models.config import preset
from letvic.models.letvic import LETVIC
from letvic.overrides import to_dict

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "spd_mini"


def reporting_tiny_model(seed: int = 0) -> LETVIC:
    """The tiny preset, randomly initialised, whose lifecycle births and reports every query (so that tracks,
    their ids and their boxes are compared, not empty lists)."""
    cfg = preset("tiny")
    cfg = replace(cfg, tracking=replace(cfg.tracking, birth_score=0.0, report_score=0.0, miss_score=0.0))
    torch.manual_seed(seed)
    return LETVIC(cfg).eval()


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """A weights file of :func:`reporting_tiny_model` as training writes one."""
    model = reporting_tiny_model()
    path = tmp_path_factory.mktemp("runtime_model") / "tiny.safetensors"
    save_weights(path, model.state_dict(), {"model": to_dict(model.cfg)})
    return path


@pytest.fixture
def tiny_model() -> LETVIC:
    return reporting_tiny_model()
