"""A matplotlib bird's-eye view of one cooperative frame in the vehicle LiDAR frame.

``draw_bev`` draws onto an Axes: the vehicle and the (transformed) infrastructure point clouds in two
colours, ground-truth boxes with heading ticks, the infrastructure field of view, and optionally
predicted boxes coloured by track id and missed ground truth dashed. ``plot_frame`` renders a
``CooperativeFrame`` to a PNG. Matplotlib is imported inside the functions (Agg backend).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from letvic.data.structures import CooperativeFrame
from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import transform_points, yaw_of

VEHICLE_COLOUR = "#1f77b4"
INFRA_COLOUR = "#ff7f0e"
GT_COLOUR = "#2ca02c"


@dataclass(frozen=True)
class FieldOfView:
    """A horizontal sensor fan in the drawing frame.

    Attributes:
        origin: (2,) sensor position (metres); heading: fan centre direction (radians);
        half_angle: half the horizontal field (radians; pi for 360 degrees); range_m: drawn radius.
    """

    origin: np.ndarray
    heading: float
    half_angle: float
    range_m: float

    @classmethod
    def from_points(cls, T_dst_from_sensor: np.ndarray, points_sensor: np.ndarray) -> FieldOfView:
        """Estimate the fan from the points themselves (azimuth 0.5-99.5 percentiles, 99th range)."""
        p = np.asarray(points_sensor)[:, :2]
        if len(p) < 10:
            return cls(T_dst_from_sensor[:2, 3].copy(), yaw_of(T_dst_from_sensor), np.pi, 100.0)
        az = np.arctan2(p[:, 1], p[:, 0])
        lo, hi = np.percentile(az, [0.5, 99.5])
        half = np.pi if hi - lo > 1.9 * np.pi else (hi - lo) / 2
        center = (hi + lo) / 2
        rng = float(np.percentile(np.hypot(p[:, 0], p[:, 1]), 99))
        return cls(T_dst_from_sensor[:2, 3].copy(), yaw_of(T_dst_from_sensor) + center, float(half), rng)


def _track_colour(track_id: str) -> tuple[float, float, float, float]:
    import matplotlib

    cmap = matplotlib.colormaps["tab20"]
    h = sum((i + 1) * ord(c) for i, c in enumerate(str(track_id)))
    return cmap(h % 20)


def _draw_boxes(ax, boxes: Boxes3D, colours, linestyle: str = "-", linewidth: float = 1.0) -> None:
    corners = boxes.corners_bev()
    for i in range(len(boxes)):
        c = colours[i] if isinstance(colours, list) else colours
        poly = np.vstack([corners[i], corners[i][:1]])
        ax.plot(poly[:, 0], poly[:, 1], linestyle=linestyle, color=c, linewidth=linewidth)
        front = corners[i][[0, 3]].mean(axis=0)  # front edge centre (front-left, front-right)
        ax.plot([boxes.center[i, 0], front[0]], [boxes.center[i, 1], front[1]], color=c, linewidth=linewidth)


def draw_bev(ax, vehicle_points: np.ndarray, infrastructure_points: np.ndarray | None = None,
             gt: Boxes3D | None = None, infra_fov: FieldOfView | None = None,
             predictions: Boxes3D | None = None, prediction_track_ids: np.ndarray | None = None,
             missed_gt: np.ndarray | None = None, extent_m: float = 60.0, max_points: int = 60000,
             title: str = "") -> None:
    """Draw one frame's bird's-eye view onto ``ax`` (everything in the same frame, metres).

    Args:
        ax: a matplotlib Axes.
        vehicle_points: (N, >=2) vehicle LiDAR points.
        infrastructure_points: (M, >=2) infrastructure points already in the drawing frame, or None.
        gt: ground-truth boxes (solid green, heading tick from the centre to the front).
        infra_fov: the infrastructure field of view (drawn as a fan outline).
        predictions: predicted boxes; coloured by ``prediction_track_ids`` (K,) when given.
        missed_gt: (len(gt),) bool: ground truth not matched by any prediction, drawn dashed red.
        extent_m: half width of the drawn square around the origin.
        max_points: at most this many points per cloud are drawn (uniform subsample, fixed seed).
        title: the axes title.
    """
    sub = np.random.default_rng(0)

    def thin(p):
        return p if len(p) <= max_points else p[sub.choice(len(p), max_points, replace=False)]

    vp = thin(np.asarray(vehicle_points))
    ax.scatter(vp[:, 0], vp[:, 1], s=0.5, c=VEHICLE_COLOUR, linewidths=0, rasterized=True, label="vehicle LiDAR")
    if infrastructure_points is not None and len(infrastructure_points):
        ip = thin(np.asarray(infrastructure_points))
        ax.scatter(ip[:, 0], ip[:, 1], s=0.5, c=INFRA_COLOUR, linewidths=0, rasterized=True,
                   label="infrastructure LiDAR")
    if infra_fov is not None:
        a = np.linspace(infra_fov.heading - infra_fov.half_angle, infra_fov.heading + infra_fov.half_angle, 60)
        arc = infra_fov.origin + infra_fov.range_m * np.stack([np.cos(a), np.sin(a)], axis=1)
        outline = np.vstack([infra_fov.origin, arc, infra_fov.origin]) if infra_fov.half_angle < np.pi else arc
        ax.plot(outline[:, 0], outline[:, 1], color=INFRA_COLOUR, linewidth=0.8, linestyle=":")
        ax.plot(*infra_fov.origin, marker="^", color=INFRA_COLOUR, markersize=7)
    if gt is not None and len(gt):
        missed = np.zeros(len(gt), dtype=bool) if missed_gt is None else np.asarray(missed_gt, dtype=bool)
        if (~missed).any():
            _draw_boxes(ax, gt.select(~missed), GT_COLOUR, "-", 1.0)
        if missed.any():
            _draw_boxes(ax, gt.select(missed), "red", "--", 1.2)
    if predictions is not None and len(predictions):
        if prediction_track_ids is None:
            _draw_boxes(ax, predictions, "magenta", "-", 0.9)
        else:
            _draw_boxes(ax, predictions, [_track_colour(t) for t in prediction_track_ids], "-", 0.9)
            for i, t in enumerate(prediction_track_ids):
                ax.text(predictions.center[i, 0], predictions.center[i, 1], str(t), fontsize=5,
                        color=_track_colour(t), clip_on=True)
    ax.plot(0, 0, marker="s", color="black", markersize=5)  # the ego LiDAR
    ax.set_xlim(-extent_m, extent_m)
    ax.set_ylim(-extent_m, extent_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, vehicle LiDAR)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(loc="upper right", fontsize=6, markerscale=20)


def plot_frame(frame: CooperativeFrame, out_png: str | Path, predictions: Boxes3D | None = None,
               prediction_track_ids: np.ndarray | None = None, missed_gt: np.ndarray | None = None,
               extent_m: float = 60.0, dpi: int = 150) -> Path:
    """Render a cooperative frame (both clouds in the vehicle LiDAR frame, GT, infra field) to a PNG.

    Returns the written path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    inf_pts, fov = None, None
    if frame.infrastructure is not None and frame.T_veh_from_inf is not None:
        inf_pts = transform_points(frame.T_veh_from_inf, frame.infrastructure.points)
        fov = FieldOfView.from_points(frame.T_veh_from_inf, frame.infrastructure.points)
    fig, ax = plt.subplots(figsize=(8, 8))
    title = (f"sequence {frame.sequence_id}  vehicle frame {frame.frame_id}  GT {len(frame.gt)}  "
             f"latency {1000 * frame.latency_s:.0f} ms")
    draw_bev(ax, frame.vehicle.points, inf_pts, frame.gt.boxes, fov, predictions, prediction_track_ids, missed_gt,
             extent_m=extent_m, title=title)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return out
