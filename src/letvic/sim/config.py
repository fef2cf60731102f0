"""Typed configuration of the cooperative LiDAR simulator, with the presets demo / benchmark / sparse.

Every magnitude that shapes the data (sensor layout, traffic density, timing, calibration error,
noise) is a field here with its unit; ``preset(name)`` returns a ready ``SimConfig`` and
``SimConfig.replace(...)`` gives overrides (the CLI flags map onto it).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from letvic.errors import ConfigError


BEAM_LAYOUTS: tuple[str, ...] = ("uniform", "dense_horizon")

#: upper bounds that keep a simulation finite in time and memory (a real LiDAR has at most 128 beams
#: and an azimuth step of about 0.1 degrees; SPD's sequences last 10-20 s at 10 Hz)
MAX_BEAMS: int = 512
MIN_AZIMUTH_RES_DEG: float = 0.01
MAX_SEQUENCE_SECONDS: float = 600.0
MAX_FRAME_RATE_HZ: float = 100.0
MAX_SEQUENCES: int = 10000


def check_numbers(cfg: object, prefix: str = "") -> None:
    """Refuse a non-finite number in any numeric field of the dataclass ``cfg`` (tuples entry by entry), and
    a non-integer where the field's default is an integer, naming the field as ``PREFIXNAME``."""
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        default = f.default if f.default is not dataclasses.MISSING else None
        values = value if isinstance(value, tuple) else (value,)
        if isinstance(default, tuple) and default:
            defaults = default if len(default) == len(values) else (default[0],) * len(values)
        else:
            defaults = (default,) * len(values)
        for v, d in zip(values, defaults):
            if isinstance(d, bool) or isinstance(d, str) or d is None or dataclasses.is_dataclass(d):
                continue
            if isinstance(d, int) and (isinstance(v, bool) or not isinstance(v, int)):
                raise ConfigError(f"{prefix}{f.name}: expected an integer, got {value!r}")
            if isinstance(d, float) and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
                raise ConfigError(f"{prefix}{f.name}: expected a finite number, got {value!r}")


def _check_span(name: str, span: tuple, low: float, strict: bool = False) -> None:
    """A (min, max) pair with ``low <= min <= max`` (``low < min`` when ``strict``)."""
    if len(span) != 2 or not (span[0] > low if strict else span[0] >= low) or span[1] < span[0]:
        raise ConfigError(f"{name} must be (min, max) with {'min > ' if strict else 'min >= '}{low:g} and max >= min, "
                          f"got {span}")


@dataclass(frozen=True)
class LidarConfig:
    """A spinning (or fan-limited) LiDAR with a regular grid of rays in its own frame.

    Attributes:
        beams: number of laser rows.
        elevation_min_deg, elevation_max_deg: vertical field in the sensor's own frame (degrees).
        azimuth_res_deg: horizontal step between columns (degrees).
        azimuth_fov_deg: horizontal field (360 for a spinning LiDAR; a fan centred on +x otherwise).
        max_range_m: returns beyond this range are lost (metres).
        range_noise_m: standard deviation of the Gaussian range noise (metres).
        dropout: probability that a return is lost at random.
        height_m: mount height of the sensor above the ground (metres).
        pitch_deg: downward pitch of the sensor (degrees, positive looks down).
        beam_layout: "uniform" (evenly spaced beams) or "dense_horizon" (like the 40-beam units of
            V2X-Seq vehicles: 5/8 of the beams spaced finely within -7..+2 degrees, the rest coarse).
    """

    beams: int = 32
    elevation_min_deg: float = -25.0
    elevation_max_deg: float = 15.0
    azimuth_res_deg: float = 0.2
    azimuth_fov_deg: float = 360.0
    max_range_m: float = 120.0
    range_noise_m: float = 0.02
    dropout: float = 0.05
    height_m: float = 1.9
    pitch_deg: float = 0.0
    beam_layout: str = "uniform"

    def validate(self, name: str) -> None:
        """Raise ``ConfigError`` naming ``name.FIELD`` when a value is not finite or out of range."""
        check_numbers(self, f"{name}.")
        if not 1 <= self.beams <= MAX_BEAMS:
            raise ConfigError(f"{name}.beams must be in [1, {MAX_BEAMS}], got {self.beams}")
        if not -90 <= self.elevation_min_deg < self.elevation_max_deg <= 90:
            raise ConfigError(f"{name}: need -90 <= elevation_min_deg < elevation_max_deg <= 90, got "
                              f"{self.elevation_min_deg}, {self.elevation_max_deg}")
        if not 0 < self.azimuth_fov_deg <= 360 or not MIN_AZIMUTH_RES_DEG <= self.azimuth_res_deg <= self.azimuth_fov_deg:
            raise ConfigError(f"{name}: azimuth_fov_deg must be in (0, 360] and azimuth_res_deg in "
                              f"[{MIN_AZIMUTH_RES_DEG:g}, azimuth_fov_deg], got {self.azimuth_fov_deg}, {self.azimuth_res_deg}")
        if self.max_range_m <= 0 or self.range_noise_m < 0 or not 0 <= self.dropout < 1:
            raise ConfigError(f"{name}: need max_range_m > 0, range_noise_m >= 0, 0 <= dropout < 1")
        if self.height_m < 0 or not -90 <= self.pitch_deg <= 90:
            raise ConfigError(f"{name}: need height_m >= 0 and pitch_deg in [-90, 90], got {self.height_m}, "
                              f"{self.pitch_deg}")
        if self.beam_layout not in BEAM_LAYOUTS:
            raise ConfigError(f"{name}.beam_layout must be one of {', '.join(BEAM_LAYOUTS)}, got {self.beam_layout!r}")

    def elevations_deg(self) -> list[float]:
        """The beam elevations in the sensor frame (degrees, ascending)."""
        lo, hi, n = self.elevation_min_deg, self.elevation_max_deg, self.beams
        if self.beam_layout == "uniform" or n < 8 or not lo < -7.0 < 2.0 < hi:
            return [lo + (hi - lo) * i / max(n - 1, 1) for i in range(n)]
        n_mid = (5 * n) // 8
        n_low = (n - n_mid) * 2 // 3
        n_high = n - n_mid - n_low
        low = [lo + (-7.0 - lo) * i / n_low for i in range(n_low)]
        mid = [-7.0 + 9.0 * i / max(n_mid - 1, 1) for i in range(n_mid)]
        high = [2.0 + (hi - 2.0) * (i + 1) / n_high for i in range(n_high)]
        return low + mid + high


def _vehicle_lidar() -> LidarConfig:
    return LidarConfig(beam_layout="dense_horizon")


def _infrastructure_lidar() -> LidarConfig:
    return LidarConfig(
        beams=64, elevation_min_deg=-22.0, elevation_max_deg=8.0, azimuth_res_deg=0.125,
        azimuth_fov_deg=100.0, max_range_m=150.0, range_noise_m=0.02, dropout=0.03, height_m=6.0,
        pitch_deg=12.0,
    )


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a simulated V2X-Seq-SPD dataset.

    Attributes:
        sequences: number of cooperative sequences.
        seconds: length of each sequence (seconds).
        frame_rate_hz: sweep rate of both sensors (Hz).
        seed: master seed; the whole dataset is a function of (config, seed).
        split_fractions: (train, val, test) shares of the sequences (by sequence).
        extra_train_sequences: this many more sequences, simulated after the ``sequences`` ones and all put in
            train. The first ``sequences`` are the same files with the same split as a dataset without them
            (sequence i depends only on (seed, i)), so a larger training set keeps the val and test scenes of
            its preset: ``--preset benchmark --extra-train-sequences 40`` trains on 52 sequences and is scored
            on the benchmark's 4 val sequences.
        vehicle_lidar, infrastructure_lidar: the two sensors.
        infra_phase_max_s: the infrastructure clock lags the vehicle clock by a per-sequence phase
            drawn uniformly in [0, infra_phase_max_s] (seconds).
        calib_error_m: per-sequence translation error of the written virtuallidar_to_world, drawn
            with a uniform direction and a magnitude uniform in [0.3, 1] x calib_error_m (metres).
        calib_error_deg: per-sequence yaw error, uniform in [-1, 1] x calib_error_deg (degrees).
        system_error_fraction: ``system_error_offset`` estimates this share of the true (dx, dy) error.
        system_error_noise_m: standard deviation of the noise on ``system_error_offset`` (metres).
        localization_noise_m, localization_noise_deg: per-frame noise of the written novatel_to_world.
        virtual_lidar_height_m: height above the ground of the origin of the written infrastructure
            frame (metres). SPD's virtual LiDAR frame is gravity-aligned and its z = 0 plane is not the
            ground; LET-VIC's infrastructure range (z in [-5, 3] m) implies the ground lies well inside
            it, so the frame sits on the sensor's vertical line at this height, not at the sensor.
        infra_drop_rate: share of infrastructure sweeps lost (not written; the cooperative entry still
            names them, as a dropped frame looks in the real data, and readers fall back to
            vehicle-only there). The cooperative labels stay the union of both sides.
        min_points: an actor is labelled by a side when it has at least this many points there.
        lanes_per_direction: (min, max) lanes per direction, drawn per road and sequence.
        vehicle_rate_per_lane_hz: Poisson arrival rate of vehicles per entry lane (1/s).
        pedestrians: (min, max) pedestrians per sequence.
        cyclist_share: share of arriving road users that are two/three-wheelers.
        parked_per_curb: (min, max) parked vehicles per curb segment.
        clutter_per_corner: (min, max) poles and trees per corner.
        ego_speed_mps: (min, max) desired speed of the ego car (m/s).
        ego_start_m: (min, max) distance of the ego car before the stop line at the start (metres).
        infra_corner_offset_m: the pole stands this far beyond the road corner, diagonally (metres),
            looking at the intersection centre.
        infra_roadside_m: when > 0, the pole stands instead beside one road arm this far from the centre
            (metres), looking outwards along it: only sequences and frames where the ego car drives on
            that arm overlap with it.
        signal_green_s: (min, max) green time per phase (seconds), yellow + all-red = 4 s.
        warmup_s: traffic simulated before recording starts, so queues exist at t = 0 (seconds).
        sim_dt_s: step of the traffic simulation (seconds); poses are interpolated in between.
    """

    sequences: int = 3
    seconds: float = 6.0
    frame_rate_hz: float = 10.0
    seed: int = 0
    split_fractions: tuple[float, float, float] = (0.6, 0.2, 0.2)
    extra_train_sequences: int = 0
    vehicle_lidar: LidarConfig = field(default_factory=_vehicle_lidar)
    infrastructure_lidar: LidarConfig = field(default_factory=_infrastructure_lidar)
    infra_phase_max_s: float = 0.06
    calib_error_m: float = 1.0
    calib_error_deg: float = 0.5
    system_error_fraction: float = 0.7
    system_error_noise_m: float = 0.1
    localization_noise_m: float = 0.02
    localization_noise_deg: float = 0.05
    virtual_lidar_height_m: float = 2.0
    infra_drop_rate: float = 0.0
    min_points: int = 5
    lanes_per_direction: tuple[int, int] = (2, 3)
    vehicle_rate_per_lane_hz: float = 0.12
    pedestrians: tuple[int, int] = (6, 14)
    cyclist_share: float = 0.15
    parked_per_curb: tuple[int, int] = (0, 3)
    clutter_per_corner: tuple[int, int] = (2, 5)
    ego_speed_mps: tuple[float, float] = (5.0, 12.0)
    ego_start_m: tuple[float, float] = (30.0, 60.0)
    infra_corner_offset_m: float = 3.0
    infra_roadside_m: float = 0.0
    signal_green_s: tuple[float, float] = (12.0, 20.0)
    warmup_s: float = 25.0
    sim_dt_s: float = 0.05

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ``ConfigError`` naming the field when a value is not finite (every numeric field, tuples
        entry by entry, and those of both LiDARs), not an integer where one is expected, or out of range."""
        if not isinstance(self.vehicle_lidar, LidarConfig) or not isinstance(self.infrastructure_lidar, LidarConfig):
            raise ConfigError("vehicle_lidar and infrastructure_lidar must be LidarConfig values")
        check_numbers(self)
        if not 1 <= self.sequences <= MAX_SEQUENCES:
            raise ConfigError(f"sequences must be in [1, {MAX_SEQUENCES}], got {self.sequences}")
        if not 0 <= self.extra_train_sequences <= MAX_SEQUENCES - self.sequences:
            raise ConfigError(f"extra_train_sequences must be in [0, {MAX_SEQUENCES - self.sequences}] "
                              f"(sequences + extra_train_sequences <= {MAX_SEQUENCES}), got {self.extra_train_sequences}")
        if self.seed < 0:
            raise ConfigError(f"seed must be >= 0, got {self.seed}")
        if not 0 < self.seconds <= MAX_SEQUENCE_SECONDS:
            raise ConfigError(f"seconds must be in (0, {MAX_SEQUENCE_SECONDS:g}], got {self.seconds}")
        if not 0 < self.frame_rate_hz <= MAX_FRAME_RATE_HZ:
            raise ConfigError(f"frame_rate_hz must be in (0, {MAX_FRAME_RATE_HZ:g}], got {self.frame_rate_hz}")
        if len(self.split_fractions) != 3 or min(self.split_fractions) < 0 or sum(self.split_fractions) <= 0:
            raise ConfigError(f"split_fractions must be 3 non-negative shares, got {self.split_fractions}")
        if not 0 <= self.infra_phase_max_s < 1.0 / self.frame_rate_hz:
            raise ConfigError(
                f"infra_phase_max_s must be in [0, one frame period {1.0 / self.frame_rate_hz:.3f} s), "
                f"got {self.infra_phase_max_s}"
            )
        for name in ("calib_error_m", "calib_error_deg", "system_error_noise_m", "localization_noise_m",
                     "localization_noise_deg"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0 <= self.system_error_fraction <= 1:
            raise ConfigError(f"system_error_fraction must be in [0, 1], got {self.system_error_fraction}")
        if not 0 <= self.virtual_lidar_height_m <= 10:
            raise ConfigError(f"virtual_lidar_height_m must be in [0, 10] m, got {self.virtual_lidar_height_m}")
        if not 0 <= self.infra_drop_rate < 1:
            raise ConfigError(f"infra_drop_rate must be in [0, 1), got {self.infra_drop_rate}")
        if self.min_points < 1:
            raise ConfigError(f"min_points must be >= 1, got {self.min_points}")
        lo, hi = self.lanes_per_direction
        if not 1 <= lo <= hi <= 4:
            raise ConfigError(f"lanes_per_direction must satisfy 1 <= min <= max <= 4, got {self.lanes_per_direction}")
        if self.ego_speed_mps[0] <= 0 or self.ego_speed_mps[1] < self.ego_speed_mps[0]:
            raise ConfigError(f"ego_speed_mps must be (min > 0, max >= min), got {self.ego_speed_mps}")
        for name in ("pedestrians", "parked_per_curb", "clutter_per_corner", "ego_start_m"):
            _check_span(name, getattr(self, name), 0)
        _check_span("signal_green_s", self.signal_green_s, 0, strict=True)
        if self.vehicle_rate_per_lane_hz < 0:
            raise ConfigError(f"vehicle_rate_per_lane_hz must be >= 0, got {self.vehicle_rate_per_lane_hz}")
        if not 0 <= self.cyclist_share <= 1:
            raise ConfigError(f"cyclist_share must be in [0, 1], got {self.cyclist_share}")
        if not 0 <= self.warmup_s <= MAX_SEQUENCE_SECONDS:
            raise ConfigError(f"warmup_s must be in [0, {MAX_SEQUENCE_SECONDS:g}], got {self.warmup_s}")
        if self.infra_roadside_m < 0 or self.infra_corner_offset_m < 0:
            raise ConfigError("infra_roadside_m and infra_corner_offset_m must be >= 0")
        if self.sim_dt_s <= 0 or self.sim_dt_s > 0.2:
            raise ConfigError(f"sim_dt_s must be in (0, 0.2], got {self.sim_dt_s}")
        self.vehicle_lidar.validate("vehicle_lidar")
        self.infrastructure_lidar.validate("infrastructure_lidar")

    @property
    def frames_per_sequence(self) -> int:
        """Number of sweeps per side and sequence."""
        return max(1, int(round(self.seconds * self.frame_rate_hz)))

    def replace(self, **changes) -> SimConfig:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


PRESETS: tuple[str, ...] = ("demo", "benchmark", "sparse")


def preset(name: str) -> SimConfig:
    """The named preset.

    - ``demo``: 3 sequences x 6 s at 10 Hz, simulated in well under 2 minutes on 2 cores.
    - ``benchmark``: 20 sequences x 12 s (train / val / test 12 / 4 / 4), sized for CPU training of the
      small model and its evaluation; under 20 minutes on 2 cores.
    - ``sparse``: V2X-Sim-like: 5 Hz, the roadside unit beside one road arm 25 m from the centre looking
      outwards, with a narrower, sparser fan, so that only part of the frames have useful cooperation;
      12 sequences x 12 s (train / val / test 7 / 3 / 2 sequences, 720 frame pairs), enough to train and
      score the sparse suite's models.
    """
    match name:
        case "demo":
            return SimConfig(sequences=3, seconds=6.0)
        case "benchmark":
            return SimConfig(sequences=20, seconds=12.0, split_fractions=(0.6, 0.2, 0.2))
        case "sparse":
            infra = dataclasses.replace(_infrastructure_lidar(), azimuth_fov_deg=70.0, beams=40, max_range_m=100.0)
            return SimConfig(
                sequences=12, seconds=12.0, frame_rate_hz=5.0, infrastructure_lidar=infra,
                infra_phase_max_s=0.06, infra_roadside_m=25.0, ego_start_m=(40.0, 70.0),
            )
        case _:
            raise ConfigError(f"unknown simulator preset {name!r}; expected one of {', '.join(PRESETS)}")
