"""Typed frame structures shared by the reader, the writer, the simulator, the model and the metrics.

Arrays are numpy; points are float32, transforms float64 (4, 4) named ``T_<dst>_from_<src>``.
Frame names used in ``Boxes3D.frame``: "vehicle_lidar", "infrastructure_lidar" (SPD's gravity-aligned
virtual LiDAR), "world".
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

import numpy as np

from letvic.geometry.boxes import Boxes3D
from letvic.geometry.transforms import compose, invert


class AgentRole(enum.Enum):
    """Which sensor platform a frame comes from."""

    VEHICLE = "vehicle"
    INFRASTRUCTURE = "infrastructure"

    @property
    def lidar_frame(self) -> str:
        """The name of this role's LiDAR frame, as used in ``Boxes3D.frame``."""
        return f"{self.value}_lidar"

    @property
    def short(self) -> str:
        """SPD's short name for the side ("veh" / "inf")."""
        return "veh" if self is AgentRole.VEHICLE else "inf"


def _str_array(values, n: int) -> np.ndarray:
    if values is None:
        return np.full(n, "", dtype=object)
    arr = np.asarray(list(values), dtype=object).reshape(-1)
    if arr.shape[0] != n:
        raise ValueError(f"expected {n} entries, got {arr.shape[0]}")
    return arr


def _int_array(values, n: int) -> np.ndarray:
    if values is None:
        return np.zeros(n, dtype=np.int64)
    arr = np.asarray(values, dtype=np.int64).reshape(-1)
    if arr.shape[0] != n:
        raise ValueError(f"expected {n} entries, got {arr.shape[0]}")
    return arr


@dataclass(frozen=True)
class ObjectLabels:
    """Labelled objects of one frame: boxes plus per-object attributes (all arrays of length N).

    Attributes:
        boxes: the N boxes, in the frame named by ``boxes.frame``.
        spd_type: (N,) object array of SPD type names ("Car", ...).
        class_name: (N,) object array of mapped class names ("car", ...); "" when unmapped.
        track_id: (N,) object array of track-id strings ("002706"), unique per object and sequence.
        token: (N,) object array of label tokens ("" when unknown).
        occluded_state: (N,) int 0-3 (SPD convention: 0 = not occluded).
        truncated_state: (N,) int 0-2.
        from_side: (N,) object array, cooperative labels only: "veh", "inf" or "veh_inf"; "" otherwise.
        veh_track_id, inf_track_id: (N,) object arrays, cooperative labels only: the per-side track ids,
            "-1" where that side did not label the object.
    """

    boxes: Boxes3D
    spd_type: np.ndarray = None  # type: ignore[assignment]
    class_name: np.ndarray = None  # type: ignore[assignment]
    track_id: np.ndarray = None  # type: ignore[assignment]
    token: np.ndarray = None  # type: ignore[assignment]
    occluded_state: np.ndarray = None  # type: ignore[assignment]
    truncated_state: np.ndarray = None  # type: ignore[assignment]
    from_side: np.ndarray = None  # type: ignore[assignment]
    veh_track_id: np.ndarray = None  # type: ignore[assignment]
    inf_track_id: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.boxes)
        for name in ("spd_type", "class_name", "track_id", "token", "from_side"):
            object.__setattr__(self, name, _str_array(getattr(self, name), n))
        for name in ("veh_track_id", "inf_track_id"):
            v = getattr(self, name)
            object.__setattr__(self, name, np.full(n, "-1", dtype=object) if v is None else _str_array(v, n))
        for name in ("occluded_state", "truncated_state"):
            object.__setattr__(self, name, _int_array(getattr(self, name), n))

    @classmethod
    def empty(cls, frame: str = "vehicle_lidar") -> ObjectLabels:
        return cls(Boxes3D.empty(frame))

    def __len__(self) -> int:
        return len(self.boxes)

    def select(self, index: np.ndarray) -> ObjectLabels:
        """Subset by boolean mask or integer indices."""
        return ObjectLabels(
            boxes=self.boxes.select(index),
            spd_type=self.spd_type[index],
            class_name=self.class_name[index],
            track_id=self.track_id[index],
            token=self.token[index],
            occluded_state=self.occluded_state[index],
            truncated_state=self.truncated_state[index],
            from_side=self.from_side[index],
            veh_track_id=self.veh_track_id[index],
            inf_track_id=self.inf_track_id[index],
        )

    def transform(self, T_dst_from_src: np.ndarray, dst_frame: str) -> ObjectLabels:
        """The same labels with boxes expressed in ``dst_frame``."""
        return ObjectLabels(
            boxes=self.boxes.transform(T_dst_from_src, dst_frame),
            spd_type=self.spd_type,
            class_name=self.class_name,
            track_id=self.track_id,
            token=self.token,
            occluded_state=self.occluded_state,
            truncated_state=self.truncated_state,
            from_side=self.from_side,
            veh_track_id=self.veh_track_id,
            inf_track_id=self.inf_track_id,
        )


@dataclass
class AgentFrame:
    """One LiDAR sweep of one agent with its pose and its own labels.

    Attributes:
        role: vehicle or infrastructure.
        frame_id: SPD frame id, a 6-digit string unique per side ("000009").
        sequence_id: SPD sequence id, a 4-digit string ("0003").
        timestamp: point-cloud timestamp in seconds (SPD stores integer microseconds).
        points: (N, 4) float32 x, y, z (metres) and intensity (0-255) in this agent's LiDAR frame.
        T_world_from_ego: (4, 4) pose of the agent body in the world: for the vehicle the NovAtel
            (GNSS/INS) frame, ``novatel_to_world``; for the infrastructure the virtual LiDAR itself.
        T_ego_from_lidar: (4, 4) LiDAR mount: for the vehicle ``lidar_to_novatel``; identity for the
            infrastructure.
        labels: this side's own labels, boxes in this agent's LiDAR frame.
        intersection_loc: SPD intersection name (free text, "" if unknown).
    """

    role: AgentRole
    frame_id: str
    sequence_id: str
    timestamp: float
    points: np.ndarray
    T_world_from_ego: np.ndarray
    T_ego_from_lidar: np.ndarray = field(default_factory=lambda: np.eye(4))
    labels: ObjectLabels = None  # type: ignore[assignment]
    intersection_loc: str = ""

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float32)
        if pts.ndim != 2 or pts.shape[1] != 4:
            raise ValueError(f"{self.role.value} frame {self.frame_id}: points must be (N, 4), got {pts.shape}")
        self.points = pts
        self.T_world_from_ego = np.asarray(self.T_world_from_ego, dtype=np.float64)
        self.T_ego_from_lidar = np.asarray(self.T_ego_from_lidar, dtype=np.float64)
        if self.labels is None:
            self.labels = ObjectLabels.empty(self.role.lidar_frame)

    @property
    def T_world_from_lidar(self) -> np.ndarray:
        """(4, 4) LiDAR pose in the world: ``T_world_from_ego @ T_ego_from_lidar``."""
        return compose(self.T_world_from_ego, self.T_ego_from_lidar)


@dataclass
class CooperativeFrame:
    """What the car has at vehicle time t_v: its own sweep, the (late) infrastructure sweep, and the GT.

    Attributes:
        vehicle: the vehicle sweep at t_v.
        infrastructure: the infrastructure sweep received at t_v (taken at t_i <= t_v), or None when
            it is missing (the model then runs vehicle-only for this frame).
        T_veh_from_inf: (4, 4) infrastructure virtual-LiDAR frame -> vehicle LiDAR frame, through the
            world, with the dataset's ``system_error_offset`` (dx, dy) added to the translation; None
            when ``infrastructure`` is None.
        latency_s: t_v - t_i in seconds of the pair actually used (0.0 when infrastructure is None).
        latency_frames: the requested latency k in frames (0 for synchronous pairing).
        system_error_offset: (dx, dy) metres from the cooperative data_info (already in T_veh_from_inf).
        gt: cooperative ground truth at vehicle time, boxes in "vehicle_lidar".
    """

    vehicle: AgentFrame
    infrastructure: AgentFrame | None
    T_veh_from_inf: np.ndarray | None
    latency_s: float
    gt: ObjectLabels
    latency_frames: int = 0
    system_error_offset: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if (self.infrastructure is None) != (self.T_veh_from_inf is None):
            raise ValueError("T_veh_from_inf must be given exactly when the infrastructure frame is present")

    @property
    def sequence_id(self) -> str:
        return self.vehicle.sequence_id

    @property
    def frame_id(self) -> str:
        """The vehicle frame id: the sample token of this frame in results files."""
        return self.vehicle.frame_id

    @property
    def T_inf_from_veh(self) -> np.ndarray | None:
        return None if self.T_veh_from_inf is None else invert(self.T_veh_from_inf)

    def vehicle_only(self) -> CooperativeFrame:
        """This frame without its infrastructure sweep (as when the V2X link drops): latency 0, GT unchanged."""
        return replace(self, infrastructure=None, T_veh_from_inf=None, latency_s=0.0)


@dataclass
class Clip:
    """Consecutive cooperative frames of one sequence (oldest first)."""

    sequence_id: str
    frames: list[CooperativeFrame]

    def __len__(self) -> int:
        return len(self.frames)


@dataclass
class CooperativePair:
    """One row of the cooperative data_info: a vehicle frame, its synchronous infrastructure frame, GT.

    Attributes:
        vehicle_frame_id: the vehicle frame.
        infrastructure_frame_id: the infrastructure frame paired with it at latency 0 (None if absent).
        system_error_offset: (dx, dy) metres, the dataset's correction of the infrastructure pose.
        labels: cooperative labels at vehicle time, boxes in "vehicle_lidar", with from_side and the
            per-side track ids filled.
    """

    vehicle_frame_id: str
    infrastructure_frame_id: str | None
    system_error_offset: tuple[float, float]
    labels: ObjectLabels


@dataclass
class SequenceRecord:
    """Everything the SPD writer needs for one cooperative sequence (the simulator produces these).

    Attributes:
        sequence_id: the vehicle-side sequence id (4 digits); also the cooperative sequence key.
        infrastructure_sequence_id: the infrastructure-side sequence id (4 digits).
        vehicle_frames: vehicle sweeps in time order.
        infrastructure_frames: infrastructure sweeps in time order (may hold frames not in any pair).
        pairs: one per vehicle frame that has cooperative labels.
    """

    sequence_id: str
    infrastructure_sequence_id: str
    vehicle_frames: list[AgentFrame]
    infrastructure_frames: list[AgentFrame]
    pairs: list[CooperativePair]


@dataclass
class DatasetSplit:
    """Sequence ids per split, the ``batch_split`` part of ``cooperative-split-data-spd.json``."""

    train: list[str] = field(default_factory=list)
    val: list[str] = field(default_factory=list)
    test: list[str] = field(default_factory=list)

    def sequences(self, name: str) -> list[str]:
        """Sequence ids of split ``name`` ("train", "val", "test")."""
        if name not in ("train", "val", "test"):
            raise ValueError(f"unknown split {name!r}; expected one of train, val, test")
        return list(getattr(self, name))
