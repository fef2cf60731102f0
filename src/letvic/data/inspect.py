"""Summary and calibration sanity check of a V2X-Seq-SPD or V2X-Sim 2.0 root: what ``letvic inspect`` prints.

:func:`inspect_dataset` reads every cooperative frame once (points included, to count them) and
returns an :class:`InspectReport`: sequence / pair counts, pairs without an infrastructure frame,
the class histogram of the cooperative GT whose centre lies inside the vehicle point-cloud range
(ground plane only, ``letvic.models.config.VEHICLE_RANGE``), per-frame point and GT counts, and a
calibration check. The root's format is detected (:func:`letvic.data.formats.detect_format`) and
reported.

Calibration check: for every cooperative object labelled on both sides (``veh_track_id`` and
``inf_track_id`` both set) the vehicle-side box (matched by ``track_id == veh_track_id`` in the
vehicle label) and the infrastructure-side box (``track_id == inf_track_id`` in the label of the
entry's *synchronous* infrastructure frame, whatever the latency asked for) are compared in the
vehicle LiDAR frame. The infrastructure box is moved with ``T_veh_from_inf`` with and without the
``system_error_offset``; the report gives the median ground-plane centre distance of each. A good
calibration gives a small median (boxes of a moving object still differ by its motion between the
two sweep times), smaller with the offset than without.
"""

from __future__ import annotations

import sys
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from letvic.data.formats import DataFormat, format_of, open_dataset
from letvic.data.latency import LatencyConvention
from letvic.data.spd_reader import ReaderStats
from letvic.data.structures import AgentFrame, CooperativeFrame
from letvic.geometry.transforms import invert


@dataclass
class FrameSummary:
    """One cooperative pair as inspect reports it (see the module docstring)."""

    vehicle_frame: str
    infrastructure_frame: str | None
    latency_s: float
    T_veh_from_inf: list[list[float]] | None
    num_vehicle_points: int
    num_infrastructure_points: int
    num_gt: int
    sequence_id: str = ""


@dataclass
class CalibrationCheck:
    """Median ground-plane distance (metres) between the two sides' boxes of the same objects.

    Attributes:
        matched_objects: number of (vehicle box, infrastructure box) pairs compared.
        median_distance_with_offset: with ``system_error_offset`` applied (None without matches).
        median_distance_without_offset: with the pose chain alone.
    """

    matched_objects: int = 0
    median_distance_with_offset: float | None = None
    median_distance_without_offset: float | None = None


@dataclass
class InspectReport:
    """What ``letvic inspect`` prints (``to_json`` gives the ``--json`` object)."""

    root: str
    split: str | None
    latency_frames: int
    latency_convention: str
    sequences: int
    pairs: int
    missing_infrastructure: int
    classes: dict[str, int]
    frames: list[FrameSummary]
    calibration: CalibrationCheck
    stats: ReaderStats = field(default_factory=ReaderStats)
    data_format: str = DataFormat.SPD.value

    def to_json(self) -> dict[str, Any]:
        """A JSON-serialisable dict with the keys of issue 2 item 6 plus calibration and stats."""
        return {
            "root": self.root,
            "format": self.data_format,
            "split": self.split,
            "latency_frames": self.latency_frames,
            "latency_convention": self.latency_convention,
            "sequences": self.sequences,
            "pairs": self.pairs,
            "missing_infrastructure": self.missing_infrastructure,
            "classes": dict(self.classes),
            "calibration": asdict(self.calibration),
            "stats": asdict(self.stats),
            "frames": [asdict(f) for f in self.frames],
        }

    def format_table(self) -> str:
        """A human-readable summary: totals, classes, calibration, one row per sequence."""
        lines = [
            f"root                    {self.root}",
            f"format                  {self.data_format}",
            f"split                   {self.split or 'all'}",
            f"latency                 {self.latency_frames} frame(s), {self.latency_convention} convention",
            f"sequences               {self.sequences}",
            f"cooperative pairs       {self.pairs}",
            f"missing infrastructure  {self.missing_infrastructure}",
            "classes (in range)      " + (", ".join(f"{k} {v}" for k, v in sorted(self.classes.items())) or "none"),
        ]
        c = self.calibration
        if c.matched_objects:
            lines.append(f"calibration check       {c.matched_objects} objects on both sides: median distance "
                         f"{c.median_distance_with_offset:.3f} m with system_error_offset, "
                         f"{c.median_distance_without_offset:.3f} m without")
        else:
            lines.append("calibration check       no object is labelled on both sides")
        counted = {k: v for k, v in asdict(self.stats).items() if v}
        lines.append("reader warnings         " + (", ".join(f"{k} {v}" for k, v in counted.items()) or "none"))
        lines.append("")
        header = f"{'sequence':>8}  {'pairs':>5}  {'no infra':>8}  {'latency ms':>10}  {'veh pts':>9}  {'inf pts':>9}  {'gt':>6}"
        lines.append(header)
        lines.append("-" * len(header))
        by_seq: dict[str, list[FrameSummary]] = {}
        for f in self.frames:
            by_seq.setdefault(f.sequence_id, []).append(f)
        for seq, frames in by_seq.items():
            lat = [f.latency_s for f in frames if f.infrastructure_frame is not None]
            lat_text = f"{1000 * float(np.mean(lat)):.1f}" if lat else "-"
            lines.append(
                f"{seq:>8}  {len(frames):>5}  {sum(f.infrastructure_frame is None for f in frames):>8}  "
                f"{lat_text:>10}  {int(np.mean([f.num_vehicle_points for f in frames])):>9}  "
                f"{int(np.mean([f.num_infrastructure_points for f in frames])):>9}  "
                f"{sum(f.num_gt for f in frames):>6}"
            )
        return "\n".join(lines)


def _in_range(centers: np.ndarray, point_cloud_range: tuple[float, ...]) -> np.ndarray:
    x_min, y_min, _, x_max, y_max, _ = point_cloud_range
    return (centers[:, 0] >= x_min) & (centers[:, 0] < x_max) & (centers[:, 1] >= y_min) & (centers[:, 1] < y_max)


def _calibration_distances(frame: CooperativeFrame, infra: AgentFrame) -> tuple[list[float], list[float]]:
    """Ground-plane distances with / without offset for the objects labelled on both sides."""
    veh_index = {str(t): i for i, t in reversed(list(enumerate(frame.vehicle.labels.track_id)))}
    inf_index = {str(t): i for i, t in reversed(list(enumerate(infra.labels.track_id)))}
    T_without = invert(frame.vehicle.T_world_from_lidar) @ infra.T_world_from_lidar
    T_with = T_without.copy()
    T_with[0, 3] += frame.system_error_offset[0]
    T_with[1, 3] += frame.system_error_offset[1]
    pairs = [(veh_index[str(v)], inf_index[str(n)]) for v, n in zip(frame.gt.veh_track_id, frame.gt.inf_track_id)
             if str(v) != "-1" and str(n) != "-1" and str(v) in veh_index and str(n) in inf_index]
    if not pairs:
        return [], []
    vi, ii = np.array(pairs).T
    veh_xy = frame.vehicle.labels.boxes.center[vi, :2]
    inf_xyz = infra.labels.boxes.center[ii]
    out = []
    for T in (T_with, T_without):
        moved = inf_xyz @ T[:3, :3].T + T[:3, 3]
        out.append(np.linalg.norm(moved[:, :2] - veh_xy, axis=1).tolist())
    return out[0], out[1]


def inspect_dataset(
    root: str | Path,
    split: str | None = None,
    latency_frames: int = 0,
    latency_convention: LatencyConvention = LatencyConvention.LETVIC,
    progress: bool = True,
) -> InspectReport:
    """Read every cooperative frame of ``root`` once and summarise it.

    Args:
        root: a V2X-Seq-SPD or V2X-Sim 2.0 root.
        split: restrict to "train" / "val" / "test" (None: all entries).
        latency_frames: delay k in frames for the pairing reported in ``frames``.
        latency_convention: DAIR or LETVIC.
        progress: show a tqdm bar on stderr (only for roots of 100 pairs or more, and only on a TTY).

    Raises:
        DataFormatError / ConfigError: as :func:`letvic.data.formats.open_dataset`.
    """
    from letvic.models.config import VEHICLE_RANGE

    ds = open_dataset(root, split=split, latency_frames=latency_frames, latency_convention=latency_convention)
    classes: Counter[str] = Counter()
    frames: list[FrameSummary] = []
    with_offset: list[float] = []
    without_offset: list[float] = []
    indices: Any = range(len(ds))
    if progress and len(ds) >= 100:
        from tqdm import tqdm

        indices = tqdm(indices, desc="inspect", unit="frame", file=sys.stderr, disable=None)
    for i in indices:
        entry = ds.entries[i]
        frame = ds.get(i)
        inside = _in_range(frame.gt.boxes.center, VEHICLE_RANGE)
        classes.update(str(c) for c in frame.gt.class_name[inside])
        frames.append(FrameSummary(
            vehicle_frame=frame.frame_id,
            infrastructure_frame=None if frame.infrastructure is None else frame.infrastructure.frame_id,
            latency_s=float(frame.latency_s),
            T_veh_from_inf=None if frame.T_veh_from_inf is None else frame.T_veh_from_inf.tolist(),
            num_vehicle_points=int(frame.vehicle.points.shape[0]),
            num_infrastructure_points=0 if frame.infrastructure is None else int(frame.infrastructure.points.shape[0]),
            num_gt=len(frame.gt),
            sequence_id=frame.sequence_id,
        ))
        sync = entry.synchronous_infrastructure_frame
        if sync is None:
            continue
        if frame.infrastructure is not None and frame.infrastructure.frame_id == sync:
            infra = frame.infrastructure
        else:
            infra = ds.infrastructure_frame(sync, load_points=False)
        if infra is not None:
            a, b = _calibration_distances(frame, infra)
            with_offset += a
            without_offset += b
    calibration = CalibrationCheck(
        matched_objects=len(with_offset),
        median_distance_with_offset=float(np.median(with_offset)) if with_offset else None,
        median_distance_without_offset=float(np.median(without_offset)) if without_offset else None,
    )
    return InspectReport(
        root=str(root), split=split, latency_frames=latency_frames,
        latency_convention=ds.latency_convention.value, sequences=len(ds.sequences()), pairs=len(ds),
        missing_infrastructure=sum(f.infrastructure_frame is None for f in frames),
        classes=dict(sorted(classes.items())), frames=frames, calibration=calibration, stats=ds.stats,
        data_format=format_of(ds).value,
    )
