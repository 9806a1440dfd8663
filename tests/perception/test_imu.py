"""Tilt from the accelerometer and the camera mount (camera -> world)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.perception import (
    CameraMount,
    TiltEstimator,
    simulate_accelerometer,
    tilt_from_accelerometer,
    tilt_rotation,
)
from hrc_ompl.perception.imu import rot_x, rot_y, rot_z, rotation_matrix

ANGLES = np.radians([-30.0, -15.0, 0.0, 10.0, 30.0])


@pytest.mark.parametrize("roll", ANGLES)
@pytest.mark.parametrize("pitch", ANGLES)
def test_simulated_accelerometer_recovers_tilt(roll, pitch):
    a = simulate_accelerometer(roll, pitch)
    r, p = tilt_from_accelerometer(a[0])
    assert math.isclose(float(r), roll, abs_tol=1e-12)
    assert math.isclose(float(p), pitch, abs_tol=1e-12)


def test_tilt_conventions_are_physical():
    # Roll > 0 tilts the optical axis (+Y) up; pitch > 0 lowers the image's right edge.
    fwd = tilt_rotation(math.radians(20), 0.0) @ [0.0, 1.0, 0.0]
    assert fwd[2] > 0.3
    right = tilt_rotation(0.0, math.radians(20)) @ [1.0, 0.0, 0.0]
    assert right[2] < -0.3
    # At rest the accelerometer reads "up": R @ a is world +Z, whatever the yaw.
    for yaw in (0.0, 1.0, -2.5):
        m = CameraMount((1.0, 2.0, 3.0), yaw, math.radians(25), math.radians(-12))
        a = simulate_accelerometer(m.roll_rad, m.pitch_rad)[0]
        np.testing.assert_allclose(m.rotation @ (a / np.linalg.norm(a)), [0, 0, 1], atol=1e-12)


def test_bad_accelerometer_raises():
    with pytest.raises(InputError, match="non-zero"):
        tilt_from_accelerometer([0.0, 0.0, 0.0])
    with pytest.raises(InputError, match="NaN"):
        tilt_from_accelerometer([np.nan, 0.0, 9.8])
    with pytest.raises(InputError, match="shape"):
        tilt_from_accelerometer([1.0, 2.0])
    est = TiltEstimator()
    with pytest.raises(InputError):
        est.tilt()
    with pytest.raises(InputError, match="non-zero"):
        est.update(np.zeros((3, 3)))


def test_tilt_estimator_averages_noise(rng):
    roll, pitch = math.radians(27.0), math.radians(-18.0)
    est = TiltEstimator(time_constant_s=1.0)
    for k in range(50):
        a = simulate_accelerometer(roll, pitch, n=20, noise_std_mps2=0.3, rng=rng)
        est.update(a, 0.1 * k + np.linspace(0.0, 0.1, 20, endpoint=False))
    r, p = est.tilt()
    assert abs(r - roll) < math.radians(0.3)
    assert abs(p - pitch) < math.radians(0.3)


def test_rotation_and_transforms():
    yaw, roll, pitch = 0.7, -0.3, 0.2
    np.testing.assert_allclose(
        rotation_matrix(yaw, roll, pitch), rot_z(yaw) @ rot_y(pitch) @ rot_x(roll), atol=1e-14
    )
    m = CameraMount((0.5, -1.0, 2.0), yaw, roll, pitch)
    pts = np.random.default_rng(0).normal(size=(4, 6, 3))
    np.testing.assert_allclose(m.world_to_camera(m.camera_to_world(pts)), pts, atol=1e-12)
    assert m.world_from_camera.shape == (4, 4)


@pytest.mark.parametrize("pitch", [0.0, 0.3])
def test_looking_at_points_the_optical_axis(pitch):
    pos, tgt = np.array([3.0, 1.0, 2.2]), np.array([0.0, -0.5, 0.8])
    m = CameraMount.looking_at(pos, tgt, pitch_rad=pitch)
    axis = m.rotation @ [0.0, 1.0, 0.0]
    want = (tgt - pos) / np.linalg.norm(tgt - pos)
    np.testing.assert_allclose(axis, want, atol=1e-12)
    assert m.pitch_rad == pitch


def test_imu_axes_are_rotated_into_camera_axes():
    # An IMU mounted with x = camera forward, y = camera left, z = camera up.
    r_ic = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    m = CameraMount(imu_to_camera=r_ic)
    a_cam = simulate_accelerometer(0.2, -0.1)[0]
    a_imu = r_ic.T @ a_cam
    m2 = m.with_accelerometer(a_imu)
    assert math.isclose(m2.roll_rad, 0.2, abs_tol=1e-12)
    assert math.isclose(m2.pitch_rad, -0.1, abs_tol=1e-12)
    with pytest.raises(InputError, match="rotation"):
        CameraMount(imu_to_camera=np.diag([1.0, 1.0, -1.0]))
