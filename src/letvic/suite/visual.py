"""Visual comparison like the paper's Fig. 6: the same frames, GT and each model side by side.

Frames are the first ``n`` of the first sequence of the split, at the first latency. Each panel is a
:class:`letvic.viz.tracks.Panel` (tracks coloured by id, missed GT dashed; a vehicle-only model's
panel does not draw the infrastructure points); the first panel is the GT with its own track ids.
Tracks come from the track stage's results files (world frame), moved back into each frame's vehicle
LiDAR frame. Output: ``out/visual/<frame_id>.png`` and ``out/visual/tracks.gif`` (cached by the
keys of the runs drawn).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from letvic.suite.cache import (CacheEntryError, StageLog, entry_object, entry_text, is_fresh, mark_done, read_cached,
                                stage_key)
from letvic.suite.tracking import TrackOutput

#: bump when the pictures change for the same runs (2: a box listed under several classes is drawn once)
VISUAL_VERSION = 2


@dataclass(frozen=True)
class VisualModel:
    """One panel's source: its title, its tracked run, whether the model uses the infrastructure."""

    title: str
    track: TrackOutput
    uses_infrastructure: bool


def _predictions_in_vehicle_frame(sample, frame):
    from letvic.eval.results import FramePredictions
    from letvic.geometry.transforms import invert

    pose = frame.vehicle.T_world_from_lidar
    boxes = sample.boxes.transform(invert(pose), "vehicle_lidar")
    return FramePredictions(frame.frame_id, boxes, sample.class_name, sample.score, pose, track_id=sample.track_id)


def _parse_index(obj) -> tuple[list[Path], Path | None]:
    """(PNG paths, GIF path or None) of a ``visual.json``; :class:`CacheEntryError` unless ``pngs`` is a
    list of paths and ``gif`` a path or null."""
    listed = entry_object(obj, ("pngs", "gif"))
    if not isinstance(listed["pngs"], list) or not all(isinstance(p, str) and p for p in listed["pngs"]):
        raise CacheEntryError(f"'pngs': expected a list of paths, got {listed['pngs']!r}"[:200])
    gif = entry_text(listed, "gif", optional=True)
    return [Path(p) for p in listed["pngs"]], Path(gif) if gif else None


def visual_stage(root: Path, split: str, latency_ms: int, models: list[VisualModel], frames: int, out: Path,
                 log: StageLog) -> tuple[list[Path], Path | None]:
    """Draw the comparison (see the module docstring); returns (PNG paths, GIF path or None)."""
    folder = out / "visual"
    index = folder / "visual.json"
    key = stage_key("visual", VISUAL_VERSION, runs=[(m.title, m.track.key) for m in models], frames=int(frames),
                    latency_ms=int(latency_ms))
    if frames <= 0 or not models:
        return [], None
    if is_fresh(folder, "visual", key, log) and (listed := read_cached(index, "visual", log, _parse_index)) is not None:
        pngs, gif = listed
        if all(p.is_file() for p in pngs) and (gif is None or gif.is_file()):
            log.cached("visual", f"{len(pngs)} frames")
            return pngs, gif
    from letvic.data.formats import open_dataset
    from letvic.eval.results import FramePredictions, SampleBoxes, read_results
    from letvic.viz.tracks import Panel, plot_panels, write_gif

    start = time.perf_counter()
    ds = open_dataset(root, split=split, latency_ms=float(latency_ms))
    results = [read_results(m.track.tracking, "tracking").samples for m in models]
    first = next(iter(ds.sequences().values()))
    for old in folder.glob("*.png"):
        old.unlink()
    pngs: list[Path] = []
    for i in first[:frames]:
        frame = ds[i]
        gt = frame.gt
        panels = [Panel("GT", FramePredictions(frame.frame_id, gt.boxes, gt.class_name, np.ones(len(gt)),
                                               frame.vehicle.T_world_from_lidar, track_id=gt.track_id), True)]
        for m, samples in zip(models, results):
            sample = samples.get(frame.frame_id) or SampleBoxes.empty(frame.frame_id)
            panels.append(Panel(m.title, _predictions_in_vehicle_frame(sample, frame), m.uses_infrastructure))
        pngs.append(plot_panels(frame, panels, folder / f"{frame.frame_id}.png", dpi=60))
    gif = write_gif(pngs, folder / "tracks.gif") if pngs else None
    index.write_text(json.dumps({"pngs": [str(p) for p in pngs], "gif": str(gif) if gif else None}, indent=2))
    mark_done(folder, "visual", key, runs=[m.title for m in models])
    log.ran("visual", f"{len(pngs)} frames x {len(models) + 1} panels", start)
    return pngs, gif
