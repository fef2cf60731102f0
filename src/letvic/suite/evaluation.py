"""Evaluate stage: a tracked run's results files -> the suite's metrics (nuScenes protocol, cached).

Detection (mAP) is scored on ``detection.json``, tracking (AMOTA, AMOTP, MOTA, IDS) on
``tracking.json``, both against :func:`letvic.eval.ground_truth.build_ground_truth` of the split's
frames (:func:`letvic.data.formats.open_dataset`: a V2X-Seq-SPD or a V2X-Sim 2.0 root).
The stage writes ``metrics.json`` (the row metrics plus the full summary) next to the results files;
its key is the track stage's key plus the protocol name and this stage's version.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from letvic.data.precision import fixed_tree
from letvic.suite.cache import (CacheEntryError, StageLog, entry_number, entry_object, is_fresh, mark_done, read_cached,
                                stage_key)
from letvic.suite.rows import METRICS
from letvic.suite.tracking import TrackOutput

EVALUATE_VERSION = 1


@dataclass
class GroundTruthCache:
    """Ground truth per (root, split), read on first use (a fully cached suite reads none)."""

    _gt: dict = field(default_factory=dict)

    def get(self, root: Path, split: str):
        from letvic.data.formats import open_dataset
        from letvic.eval.ground_truth import build_ground_truth

        k = (str(root), split)
        if k not in self._gt:
            ds = open_dataset(root, split=split)
            self._gt[k] = build_ground_truth(ds.get(i, load_points=False) for i in range(len(ds)))
        return self._gt[k]


def row_metrics(summary: dict) -> dict[str, float | None]:
    """The row metrics of a :func:`letvic.eval.metrics.summary_json` summary (``_car``: the car class)."""
    car = summary.get("per_class", {}).get("car", {})
    return {"mAP": summary.get("mAP"), "mAP_car": car.get("AP"), "AMOTA": summary.get("AMOTA"),
            "AMOTA_car": car.get("AMOTA"), "AMOTP": summary.get("AMOTP"), "AMOTP_car": car.get("AMOTP"),
            "MOTA": summary.get("MOTA"), "IDS": summary.get("IDS")}


#: the values a metric of ``METRICS`` can take (nuScenes): scores and AMOTA in [0, 1], MOTA at most 1,
#: AMOTP a distance in [0, 2] m (its cut-off), IDS a count
_METRIC_BOUNDS = {"mAP": (0, 1), "mAP_car": (0, 1), "AMOTA": (0, 1), "AMOTA_car": (0, 1), "AMOTP": (0, 2),
                  "AMOTP_car": (0, 2), "MOTA": (None, 1), "IDS": (0, None)}


def parse_metrics(obj) -> dict[str, float | None]:
    """The row metrics of a ``metrics.json`` this stage wrote: each of ``METRICS`` a finite number in its
    range or null (a metric the file does not hold reads as null: not available); a
    :class:`CacheEntryError` otherwise (e.g. the file was overwritten by ``letvic evaluate --out``, or
    edited)."""
    metrics = entry_object(entry_object(obj, ("metrics",))["metrics"])
    out = {}
    for k in METRICS:
        lo, hi = _METRIC_BOUNDS[k]
        value = entry_number(metrics, k, at_least=lo, at_most=hi, optional=True)
        if k == "IDS" and value is not None and value != int(value):
            raise CacheEntryError(f"'IDS': expected a whole count, got {value!r}")
        out[k] = value
    return out


def _cached_metrics(path: Path, log: StageLog) -> dict[str, float | None] | None:
    """The row metrics in ``path``, or None when it is missing or not valid (:func:`parse_metrics`; counted
    in ``log.invalid``): the stage then runs again."""
    return read_cached(path, "evaluate", log, parse_metrics)


def evaluate_stage(track: TrackOutput, root: Path, split: str, gts: GroundTruthCache, log: StageLog,
                   what: str) -> dict[str, float | None]:
    """Metrics of a tracked run (``METRICS`` keys), from ``metrics.json`` when its key matches."""
    from letvic.eval.protocol import SPD_NUSCENES_V1

    key = stage_key("evaluate", EVALUATE_VERSION, track=track.key, protocol=SPD_NUSCENES_V1.name)
    out = track.folder / "metrics.json"
    if is_fresh(track.folder, "evaluate", key, log) and (cached := _cached_metrics(out, log)) is not None:
        log.cached("evaluate", what)
        return cached
    from letvic.eval.metrics import evaluate_detection, evaluate_tracking, summary_json
    from letvic.eval.results import read_results

    start = time.perf_counter()
    gt = gts.get(root, split)
    det = evaluate_detection(gt, read_results(track.detection, "detection"))
    trk = evaluate_tracking(gt, read_results(track.tracking, "tracking"))
    summary = fixed_tree(summary_json(det, trk))  # the values written: letvic.data.precision
    metrics = row_metrics(summary)  # equal to what a cached run reads back
    out.write_text(json.dumps({"metrics": metrics, "summary": summary}, indent=2), encoding="utf-8")
    mark_done(track.folder, "evaluate", key, track=track.key)
    log.ran("evaluate", what, start)
    return metrics
