import numpy as np
import pytest

from letvic.baselines.ab3dmot import BoxKalmanFilter, KalmanNoise, orientation_correction

Z0 = np.array([1.0, 2.0, 3.0, 0.5, 4.0, 2.0, 1.5])


def test_initial_state_and_covariance():
    kf = BoxKalmanFilter(Z0)
    np.testing.assert_allclose(kf.state, np.r_[Z0, 0.0, 0.0, 0.0])
    # identity, velocity block x1000 first, then all x10
    np.testing.assert_allclose(kf.covariance, np.diag([10.0] * 7 + [10000.0] * 3))


def test_predict_hand_computed():
    kf = BoxKalmanFilter(Z0)
    box = kf.predict()
    np.testing.assert_allclose(box, Z0)  # zero initial velocity
    P = kf.covariance
    # P' = F P F^T + Q, F couples x with vx; Q = I with the velocity block x0.01
    assert P[0, 0] == pytest.approx(10.0 + 10000.0 + 1.0)
    assert P[0, 7] == pytest.approx(10000.0)
    assert P[7, 7] == pytest.approx(10000.0 + 0.01)
    assert P[3, 3] == pytest.approx(11.0)
    assert P[4, 4] == pytest.approx(11.0)
    assert P[0, 1] == 0.0 and P[0, 8] == 0.0


def test_update_hand_computed():
    kf = BoxKalmanFilter(Z0)
    kf.predict()
    z = Z0.copy()
    z[0] += 1.0  # moved 1 m along x
    kf.update(z)
    s = 10011.0 + 1.0  # innovation variance of x: P'00 + R00
    x = kf.state
    assert x[0] == pytest.approx(1.0 + 10011.0 / s)
    assert x[7] == pytest.approx(10000.0 / s)  # the gain of vx is P'07 / S
    np.testing.assert_allclose(x[[1, 2, 3, 4, 5, 6, 8, 9]], np.r_[Z0[[1, 2, 3, 4, 5, 6]], 0.0, 0.0], atol=1e-12)
    P = kf.covariance
    assert P[0, 0] == pytest.approx(10011.0 - 10011.0**2 / s)
    assert P[0, 7] == pytest.approx(10000.0 - 10011.0 * 10000.0 / s)
    assert P[7, 7] == pytest.approx(10000.01 - 10000.0**2 / s)
    assert P[3, 3] == pytest.approx(11.0 - 121.0 / 12.0)


def test_second_predict_uses_velocity():
    kf = BoxKalmanFilter(Z0)
    kf.predict()
    z = Z0.copy()
    z[0] += 1.0
    kf.update(z)
    vx = kf.state[7]
    x = kf.state[0]
    assert kf.predict()[0] == pytest.approx(x + vx)


def test_noise_scales_are_used():
    kf = BoxKalmanFilter(Z0, KalmanNoise(initial_scale=2.0, initial_velocity_scale=5.0, measurement_variance=4.0))
    np.testing.assert_allclose(np.diag(kf.covariance), [2.0] * 7 + [10.0] * 3)
    kf.predict()
    kf.update(Z0 + np.r_[2.0, 0, 0, 0, 0, 0, 0])
    p = 2.0 + 10.0 + 1.0
    assert kf.state[0] == pytest.approx(1.0 + 2.0 * p / (p + 4.0))
    with pytest.raises(ValueError):
        KalmanNoise(measurement_variance=0.0)


@pytest.mark.parametrize(
    "pred, obs, expected",
    [
        (0.1, 0.3, 0.1),  # already within 90 degrees: unchanged
        (0.1, np.pi - 0.05, 0.1 + np.pi),  # flipped: move the prediction by pi
        (-3.0, 3.0, -3.0 + 2 * np.pi),  # across the wrap: within 90 degrees after +2 pi
        (0.0, -np.pi / 2 - 0.1, -np.pi),  # just past 90 degrees
    ],
)
def test_orientation_correction(pred, obs, expected):
    out = orientation_correction(pred, obs)
    assert abs(out - obs) <= np.pi / 2 + 1e-12
    assert np.cos(out - expected) == pytest.approx(1.0)
    assert np.sin(out - expected) == pytest.approx(0.0, abs=1e-12)


def test_update_with_flipped_heading_does_not_average():
    kf = BoxKalmanFilter(np.r_[0.0, 0.0, 0.0, 0.1, 4.0, 2.0, 1.5])
    kf.predict()
    obs = np.pi - 0.05  # the detector reports the heading flipped by pi (and off by 0.15 rad)
    kf.update(np.r_[0.0, 0.0, 0.0, obs, 4.0, 2.0, 1.5])
    yaw = kf.state[3]
    # prediction moved to 0.1 + pi, then pulled towards obs with gain 11/12
    expected = (0.1 + np.pi) + 11.0 / 12.0 * (obs - (0.1 + np.pi))
    assert np.cos(yaw - expected) == pytest.approx(1.0)
    assert -np.pi <= yaw < np.pi
    assert abs(np.cos(yaw)) > 0.95  # never near +-90 degrees (the average of the two headings)


def test_rejects_bad_measurement():
    with pytest.raises(ValueError):
        BoxKalmanFilter(np.zeros(6))
    kf = BoxKalmanFilter(Z0)
    with pytest.raises(ValueError):
        kf.update(np.r_[Z0[:6], np.nan])
