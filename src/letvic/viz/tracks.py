"""Tracking pictures: side-by-side BEV panels of several models' tracks on the same frames, and GIFs.

Each panel shows both point clouds in the vehicle frame, the ground truth (missed GT dashed red:
no reported box of the right class within ``match_distance_m``), and the reported boxes coloured
by track id (the colour of an id is stable across frames). A box listed under several classes (a track
with ``TrackingConfig.track_classes`` > 1) is drawn once, as its best-scoring entry (:func:`distinct_boxes`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from letvic.data.structures import CooperativeFrame
from letvic.eval.results import FramePredictions
from letvic.geometry.transforms import transform_points
from letvic.viz.bev import FieldOfView, draw_bev


@dataclass
class Panel:
    """One model's view of a frame: its name, its tracking predictions, whether it saw the infrastructure."""

    title: str
    predictions: FramePredictions
    uses_infrastructure: bool = True


def distinct_boxes(pred: FramePredictions) -> FramePredictions:
    """``pred`` with one entry per distinct box (centre, size and yaw equal): the best-scoring entry of each,
    in their original order. A tracker that lists one box under several class hypotheses then shows one
    object per box."""
    if len(pred.boxes) < 2:
        return pred
    b = pred.boxes
    rows = np.concatenate([b.center, b.size, b.yaw[:, None]], axis=1)
    order = np.argsort(-pred.score, kind="stable")
    _, first = np.unique(rows[order], axis=0, return_index=True)
    keep = np.sort(order[first])
    if len(keep) == len(rows):
        return pred
    return FramePredictions(pred.frame_id, b.select(keep), pred.class_name[keep], pred.score[keep],
                            pred.T_world_from_lidar, track_id=pred.track_id[keep])


def missed_ground_truth(frame: CooperativeFrame, pred: FramePredictions, match_distance_m: float = 2.0) -> np.ndarray:
    """(G,) bool: GT boxes with no predicted box of the same class within ``match_distance_m`` (ground plane)."""
    g = frame.gt
    missed = np.ones(len(g), dtype=bool)
    if len(pred.boxes) == 0 or len(g) == 0:
        return missed
    d = np.linalg.norm(g.boxes.center[:, None, :2] - pred.boxes.center[None, :, :2], axis=-1)
    same = g.class_name[:, None] == pred.class_name[None, :]
    return ~((d <= match_distance_m) & same).any(axis=1)


def plot_panels(frame: CooperativeFrame, panels: list[Panel], out_png: str | Path, extent_m: float = 55.0,
                dpi: int = 90) -> Path:
    """Render one frame with one BEV panel per model, side by side, to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    inf_pts = fov = None
    if frame.infrastructure is not None and frame.T_veh_from_inf is not None:
        inf_pts = transform_points(frame.T_veh_from_inf, frame.infrastructure.points)
        fov = FieldOfView.from_points(frame.T_veh_from_inf, frame.infrastructure.points)
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 6), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        pred = distinct_boxes(panel.predictions)
        missed = missed_ground_truth(frame, pred)
        # a vehicle-only model does not see the infrastructure points: its panel does not draw them
        shows_inf = panel.uses_infrastructure
        draw_bev(ax, frame.vehicle.points, inf_pts if shows_inf else None, frame.gt.boxes, fov if shows_inf else None,
                 pred.boxes, pred.track_id, missed, extent_m=extent_m,
                 title=f"{panel.title}  frame {frame.frame_id}  tracks {len(pred.boxes)}  missed GT {int(missed.sum())}"
                       f"/{len(missed)}")
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return out


def write_gif(pngs: list[Path], out_gif: str | Path, frame_ms: int = 200) -> Path:
    """Assemble PNG frames (same size) into a looping GIF."""
    from PIL import Image

    if not pngs:
        raise ValueError("write_gif needs at least one PNG frame")
    images = [Image.open(p).convert("P", palette=Image.Palette.ADAPTIVE, colors=128) for p in pngs]
    out = Path(out_gif)
    images[0].save(out, save_all=True, append_images=images[1:], duration=frame_ms, loop=0, optimize=True)
    return out
