"""AB3DMOT's constant-velocity Kalman filter of one 3-D box (a thin layer over filterpy).

State (10,): ``x, y, z, yaw, l, w, h, vx, vy, vz`` - the box centre (m), heading (rad), size (m) and
the centre's velocity in metres **per frame** (the filter has no notion of time: one ``predict`` is
one frame). Measurement (7,): the first seven state entries, i.e. a detected box.

Model (REFERENCE section 6, as released with AB3DMOT and DAIR-V2X):

- transition ``F``: identity plus ``x += vx, y += vy, z += vz``; heading and size are constant;
- measurement ``H``: the first 7 rows of the 10 x 10 identity;
- initial covariance ``P0``: identity, velocity block x1000 (the velocity is unobserved at birth),
  then everything x10, i.e. diag(10 x7, 10000 x3);
- process noise ``Q``: identity with the velocity block x0.01;
- measurement noise ``R``: identity.

Orientation correction: a detector may report a box's heading flipped by pi. Before each update the
predicted heading is moved by a multiple of pi so that it lies within 90 degrees of the observed one
(:func:`orientation_correction`), so that the filter never averages two opposite headings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from letvic.geometry.transforms import wrap_angle

#: index of the heading in the state and the measurement
YAW = 3
STATE_DIM = 10
MEASUREMENT_DIM = 7


@dataclass(frozen=True)
class KalmanNoise:
    """Noise model of :class:`BoxKalmanFilter` (defaults: AB3DMOT's released values).

    Attributes:
        initial_scale: factor on the whole initial covariance (10).
        initial_velocity_scale: extra factor on the initial velocity variance, applied first (1000).
        process_velocity_scale: process-noise variance of the velocity, per frame (0.01); the other
            process-noise variances are 1.
        measurement_variance: variance of every measured quantity (1, m^2 / rad^2).
    """

    initial_scale: float = 10.0
    initial_velocity_scale: float = 1000.0
    process_velocity_scale: float = 0.01
    measurement_variance: float = 1.0

    def __post_init__(self) -> None:
        for name in ("initial_scale", "initial_velocity_scale", "process_velocity_scale", "measurement_variance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"KalmanNoise.{name} must be > 0, got {getattr(self, name)}")


def orientation_correction(yaw_predicted: float, yaw_observed: float) -> float:
    """The predicted heading moved by a multiple of pi to lie within pi/2 of the observed heading.

    Both angles in radians; the result is within [yaw_observed - pi/2, yaw_observed + pi/2] and may
    leave [-pi, pi) (so that the innovation ``observed - predicted`` is the small angle).
    """
    diff = float(wrap_angle(yaw_observed - yaw_predicted))  # in [-pi, pi)
    if diff > np.pi / 2:
        diff -= np.pi
    elif diff < -np.pi / 2:
        diff += np.pi
    return float(yaw_observed - diff)


class BoxKalmanFilter:
    """Constant-velocity Kalman filter of one box (see the module docstring for the model).

    Args:
        measurement: (7,) the first detection ``x, y, z, yaw, l, w, h`` (m, rad); velocity starts at 0.
        noise: the noise model.
    """

    def __init__(self, measurement: np.ndarray, noise: KalmanNoise = KalmanNoise()) -> None:
        z = self._check(measurement)
        kf = KalmanFilter(dim_x=STATE_DIM, dim_z=MEASUREMENT_DIM)
        kf.F = np.eye(STATE_DIM)
        kf.F[0, 7] = kf.F[1, 8] = kf.F[2, 9] = 1.0
        kf.H = np.eye(MEASUREMENT_DIM, STATE_DIM)
        P = np.eye(STATE_DIM)
        P[7:, 7:] *= noise.initial_velocity_scale
        kf.P = P * noise.initial_scale
        Q = np.eye(STATE_DIM)
        Q[7:, 7:] *= noise.process_velocity_scale
        kf.Q = Q
        kf.R = np.eye(MEASUREMENT_DIM) * noise.measurement_variance
        kf.x = np.zeros((STATE_DIM, 1))
        kf.x[:MEASUREMENT_DIM, 0] = z
        kf.x[YAW, 0] = float(wrap_angle(z[YAW]))
        self._kf = kf

    @staticmethod
    def _check(measurement: np.ndarray) -> np.ndarray:
        z = np.asarray(measurement, dtype=np.float64).reshape(-1)
        if z.shape != (MEASUREMENT_DIM,) or not np.isfinite(z).all():
            raise ValueError(f"a box measurement is 7 finite values (x, y, z, yaw, l, w, h), got {measurement!r}")
        return z

    @property
    def state(self) -> np.ndarray:
        """(10,) copy of the state mean ``x, y, z, yaw, l, w, h, vx, vy, vz`` (velocity in m/frame)."""
        return self._kf.x[:, 0].copy()

    @property
    def covariance(self) -> np.ndarray:
        """(10, 10) copy of the state covariance."""
        return self._kf.P.copy()

    @property
    def box(self) -> np.ndarray:
        """(7,) the current box ``x, y, z, yaw, l, w, h`` (yaw wrapped to [-pi, pi))."""
        return self._kf.x[:MEASUREMENT_DIM, 0].copy()

    @property
    def velocity(self) -> np.ndarray:
        """(3,) the centre's velocity in metres per frame."""
        return self._kf.x[MEASUREMENT_DIM:, 0].copy()

    def predict(self) -> np.ndarray:
        """Advance one frame; returns the predicted (7,) box."""
        self._kf.predict()
        self._kf.x[YAW, 0] = float(wrap_angle(self._kf.x[YAW, 0]))
        return self.box

    def update(self, measurement: np.ndarray) -> np.ndarray:
        """Correct with a detected (7,) box (after the orientation correction); returns the new box."""
        z = self._check(measurement)
        z[YAW] = float(wrap_angle(z[YAW]))
        self._kf.x[YAW, 0] = orientation_correction(self._kf.x[YAW, 0], z[YAW])
        self._kf.update(z.reshape(-1, 1))
        self._kf.x[YAW, 0] = float(wrap_angle(self._kf.x[YAW, 0]))
        return self.box
