"""Result rows of the suite and the table arithmetic.

A :class:`ResultRow` is one model evaluated on one dataset at one latency (or "not available" with
the reason); a :class:`CostRow` is one model's size and cost. :func:`recovered_share` is the CEC
table's column: the share of what the calibration error costs that a compensation mode recovers.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

#: metric fields of a row, in table order (``_car``: the car class; else the mean over classes)
METRICS: tuple[str, ...] = ("mAP", "mAP_car", "AMOTA", "AMOTA_car", "AMOTP", "AMOTP_car", "MOTA", "IDS")


@dataclass
class ResultRow:
    """One model x dataset x latency.

    Attributes:
        suite: "latency", "cec", "sparse". model: the model name (checkpoint stem). display: its table name.
        dataset: "main", "clean", "sparse". latency_ms: requested infrastructure delay.
        status: "ok" or why there are no metrics ("not available (run with --train)").
        mAP ... IDS: metrics (mean over classes, and ``_car`` for the car class); None when not available.
        ms_per_frame: model time per frame (s of the tracking run, without data reading).
        frames, vehicle_only_frames: frames tracked and those without an infrastructure sweep.
        checkpoint_sha256, steps, budget_s, train_s, hardware: what produced the checkpoint (where known;
            :class:`letvic.suite.training.CheckpointInfo`).
    """

    suite: str
    model: str
    display: str
    dataset: str
    latency_ms: int
    status: str = "ok"
    mAP: float | None = None  # noqa: N815 - the metric's name
    mAP_car: float | None = None  # noqa: N815
    AMOTA: float | None = None  # noqa: N815
    AMOTA_car: float | None = None  # noqa: N815
    AMOTP: float | None = None  # noqa: N815
    AMOTP_car: float | None = None  # noqa: N815
    MOTA: float | None = None  # noqa: N815
    IDS: float | None = None  # noqa: N815
    ms_per_frame: float | None = None
    frames: int = 0
    vehicle_only_frames: int = 0
    checkpoint_sha256: str = ""
    steps: int | None = None
    budget_s: float | None = None
    train_s: float | None = None
    hardware: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class CostRow:
    """One model's size and cost per frame.

    Attributes:
        model, display: names. status: "ok" or why not measured.
        parameters: trainable + frozen parameter count. macs: multiply-accumulates per frame (None:
            not countable for this model).
        ms_per_frame: inference time per frame on ``device`` (tracking run at the first latency).
        peak_memory_mb: peak memory of loading the model and running frames, MiB (CPU: resident set
            growth of a fresh process; CUDA: ``torch.cuda.max_memory_allocated``; see
            :mod:`letvic.suite.cost`).
        sent_bytes_fp32, sent_bytes_fp16: bytes per frame the infrastructure sends (its BEV feature
            maps the vehicle consumes; raw points for early fusion; boxes for late fusion; 0 vehicle-only).
        raw_points_bytes: the raw infrastructure point cloud per frame (N x 4 float32), mean over frames.
        device: where it was measured. what_is_sent: description of the transmitted data.
    """

    model: str
    display: str
    status: str = "ok"
    parameters: int | None = None
    macs: int | None = None
    ms_per_frame: float | None = None
    peak_memory_mb: float | None = None
    sent_bytes_fp32: float | None = None
    sent_bytes_fp16: float | None = None
    raw_points_bytes: float | None = None
    device: str = ""
    what_is_sent: str = ""

    def to_json(self) -> dict:
        return asdict(self)


MIN_RECOVERABLE_COST = 0.01
"""Smallest cost of the calibration error (1 point of mAP / AMOTA) for which a recovered share is given:
below it the share divides run-to-run noise by a near-zero cost (0.001 of cost turned a 0.003 mAP
difference into "-3.3")."""


def recovered_share(value_mode: float | None, value_none: float | None, value_upper: float | None,
                    min_cost: float = MIN_RECOVERABLE_COST) -> float | None:
    """``(mode - none) / (upper - none)``: the share of the calibration error's cost a mode recovers.

    ``none`` is the uncompensated model on data with calibration error, ``upper`` the same model on the
    same scenes without error (what perfect calibration gives). 1.0 recovers everything, 0.0 nothing,
    negative is worse than no compensation. None when an input is missing or the error costs (next to)
    nothing (``upper - none < min_cost``: the share is undefined or noise).
    """
    if value_mode is None or value_none is None or value_upper is None:
        return None
    if any(isinstance(v, float) and math.isnan(v) for v in (value_mode, value_none, value_upper)):
        return None
    cost = value_upper - value_none
    if cost < min_cost:
        return None
    return (value_mode - value_none) / cost


def find_row(rows: list[ResultRow], suite: str, model: str, dataset: str, latency_ms: int) -> ResultRow | None:
    """The row with these keys, or None."""
    for r in rows:
        if r.suite == suite and r.model == model and r.dataset == dataset and r.latency_ms == latency_ms:
            return r
    return None
