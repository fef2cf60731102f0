"""Choose a trained model's inference lifecycle (birth / report / miss thresholds, max misses, the refresh
radius, its metre floor, score and class rules) by AMOTA on a split it was trained on - never on the
split it is scored on.

The lifecycle (:class:`letvic.models.config.TrackingConfig`) is not learned: it decides which detect
queries become tracks and when a track dies, so it moves AMOTA without changing the weights. The search
tracks the chosen sequences once per grid point and scores each run with the nuScenes tracking metrics
on the same sequences' GT. :func:`with_tracking` writes a copy of a checkpoint with the chosen values
in its metadata (tensors unchanged), which ``letvic track`` / the benchmark suite then use.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, fields, replace
from pathlib import Path

from letvic.data.formats import open_dataset
from letvic.engine.checkpoint import load_weights, save_weights
from letvic.engine.inference import check_tracking_range, track_dataset
from letvic.errors import ConfigError
from letvic.models.config import TrackingConfig
from letvic.models.letvic import LETVIC
from letvic.overrides import to_dict

#: the lifecycle fields a search may vary
SEARCHABLE = ("birth_score", "report_score", "miss_score", "max_misses", "refresh_radius", "refresh_min_m",
              "refresh_score", "refresh_class", "refresh_min_score", "refresh_from_motion", "velocity_gain",
              "coasting_report_score", "class_vote_decay", "track_classes", "duplicate_radius", "duplicate_min_m")


@dataclass(frozen=True)
class LifecycleTrial:
    """One grid point and what it scored (nuScenes tracking metrics over the searched sequences).

    Attributes:
        tracking: the full lifecycle configuration tried.
        amota, amotp, mota: metrics (AMOTP in metres). ids: identity switches.
        boxes_per_frame: reported tracked boxes per frame. ms_per_frame: model time.
    """

    tracking: TrackingConfig
    amota: float
    amotp: float
    mota: float
    ids: float
    boxes_per_frame: float
    ms_per_frame: float

    def values(self) -> dict[str, float]:
        """The searched fields of this trial."""
        return {k: getattr(self.tracking, k) for k in SEARCHABLE}


def grid_points(base: TrackingConfig, grid: dict[str, list[float]]) -> list[TrackingConfig]:
    """Every combination of ``grid`` (field -> values) applied to ``base``; fields not in the grid keep
    their value. Raises ConfigError for a field that is not searchable or an empty value list."""
    unknown = sorted(set(grid) - set(SEARCHABLE))
    if unknown:
        raise ConfigError(f"lifecycle search: cannot vary {unknown}; expected some of {list(SEARCHABLE)}")
    names = [n for n in SEARCHABLE if n in grid]
    for n in names:
        if not grid[n]:
            raise ConfigError(f"lifecycle search: no values given for {n}")
        for v in grid[n]:
            check_tracking_range(f"lifecycle search: {n}", n, v)
    types = {f.name: f.type for f in fields(TrackingConfig)}
    out = []
    for combo in itertools.product(*(grid[n] for n in names)):
        values = {n: _typed(n, types[n], v) for n, v in zip(names, combo)}
        out.append(replace(base, **values))
    return out


def _typed(name: str, kind: object, value: float) -> int | float | bool:
    """A grid value as the field's type; a bool field takes 0 or 1 only."""
    if kind in (bool, "bool"):
        if value not in (0, 1):
            raise ConfigError(f"lifecycle search: {name} is a switch, expected 0 or 1, got {value:g}")
        return bool(value)
    return int(value) if kind in (int, "int") else float(value)


def search_lifecycle(model: LETVIC, data: str | Path, split: str, grid: dict[str, list[float]],
                     sequences: int | None = None, latency_frames: int = 0,
                     progress: bool = False) -> list[LifecycleTrial]:
    """Track the first ``sequences`` sequences (None: all) of ``split`` once per grid point; trials best
    AMOTA first (ties: fewer identity switches). The model's own lifecycle is restored afterwards."""
    from letvic.eval.ground_truth import GroundTruth, ground_truth_from_spd
    from letvic.eval.metrics import evaluate_tracking, summary_json
    from letvic.eval.results import results_from_predictions

    dataset = open_dataset(data, split=split, latency_frames=latency_frames)
    chosen = sorted(dataset.sequences())[:sequences]
    if not chosen:
        raise ConfigError(f"{data}: split {split!r} has no sequence to search the lifecycle on")
    gt_all = ground_truth_from_spd(data, split)
    gt = GroundTruth({t: f for t, f in gt_all.frames.items() if f.sequence_id in chosen}, gt_all.protocol)
    original = model.cfg
    trials = []
    try:
        for tracking in grid_points(original.tracking, grid):
            model.cfg = replace(original, tracking=tracking)
            run = track_dataset(model, dataset, progress=progress, sequences=chosen)
            s = summary_json(None, evaluate_tracking(gt, results_from_predictions(run.tracking, "tracking")))
            boxes = sum(len(f.boxes) for f in run.tracking) / max(1, run.frames)
            trials.append(LifecycleTrial(tracking, s["AMOTA"] or 0.0, s["AMOTP"] or float("nan"),
                                         s["MOTA"] or 0.0, s["IDS"] or 0.0, boxes, run.ms_per_frame))
    finally:
        model.cfg = original
    return sorted(trials, key=lambda t: (-t.amota, t.ids))


def with_tracking(checkpoint: str | Path, tracking: TrackingConfig, out: str | Path) -> None:
    """Copy the LET-VIC ``checkpoint`` to ``out`` with ``tracking`` as its inference lifecycle (tensors
    unchanged; the metadata records the values it replaced under ``lifecycle_search.before``)."""
    tensors, meta = load_weights(checkpoint)
    if "model" not in meta:
        raise ConfigError(f"{checkpoint}: not a LET-VIC checkpoint (no 'model' configuration)")
    before = meta["model"].get("tracking", {})
    meta["model"]["tracking"] = to_dict(tracking)
    meta["lifecycle_search"] = {"before": before}
    save_weights(out, tensors, meta)
