"""Camera tilt from the accelerometer, and the camera mount (camera -> world).

The world point of a camera point is (DESIGN.md, plus the mounting yaw and
translation the accelerometer cannot see):

    P_w = R_z(yaw) R_y(beta) R_x(alpha) P_c + t

with the paper's names **roll alpha** (rotation about the camera's +X, the
right axis: alpha > 0 tilts the optical axis +Y *up*) and **pitch beta**
(rotation about the camera's +Y, the optical axis: beta > 0 lowers the right
edge of the image). Note that these names follow the paper; in aircraft
terms (+Y forward) alpha is the nose-up angle and beta the bank angle.

Accelerometer convention: at rest an accelerometer measures the specific
force, i.e. *minus* gravity, a vector pointing **up** with length g. In
camera axes that is ``a_c = R^T (0, 0, g)`` with ``R = R_y(beta) R_x(alpha)``
(yaw drops out), which expands to

    a_c = g * (-sin beta, sin alpha cos beta, cos alpha cos beta),

so ``alpha = atan2(a_y, a_z)`` and ``beta = atan2(-a_x, hypot(a_y, a_z))``
(unique for |beta| < 90 deg). An IMU whose axes differ from the camera's
is handled by :attr:`CameraMount.imu_to_camera`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError

__all__ = [
    "GRAVITY_MPS2",
    "CameraMount",
    "TiltEstimator",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotation_matrix",
    "simulate_accelerometer",
    "tilt_from_accelerometer",
    "tilt_rotation",
]

logger = logging.getLogger(__name__)

#: Standard gravity (m/s^2).
GRAVITY_MPS2 = 9.80665
#: An accelerometer vector shorter than this (m/s^2) carries no direction.
MIN_ACCEL_NORM_MPS2 = 1e-6
#: Relative deviation of |a| from g above which a sample is "not at rest" (warned).
REST_TOLERANCE = 0.2


def rot_x(a: ArrayLike) -> NDArray[np.float64]:
    """Rotation about +X by ``a`` rad; ``(...)`` -> ``(..., 3, 3)``."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([o, z, z, z, c, -s, z, s, c], axis=-1).reshape(*a.shape, 3, 3)


def rot_y(b: ArrayLike) -> NDArray[np.float64]:
    """Rotation about +Y by ``b`` rad; ``(...)`` -> ``(..., 3, 3)``."""
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(b), np.sin(b)
    o, z = np.ones_like(b), np.zeros_like(b)
    return np.stack([c, z, s, z, o, z, -s, z, c], axis=-1).reshape(*b.shape, 3, 3)


def rot_z(g: ArrayLike) -> NDArray[np.float64]:
    """Rotation about +Z by ``g`` rad; ``(...)`` -> ``(..., 3, 3)``."""
    g = np.asarray(g, dtype=np.float64)
    c, s = np.cos(g), np.sin(g)
    o, z = np.ones_like(g), np.zeros_like(g)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1).reshape(*g.shape, 3, 3)


def tilt_rotation(roll: ArrayLike, pitch: ArrayLike) -> NDArray[np.float64]:
    """``R_y(pitch) R_x(roll)``: the gravity-aligned part of camera -> world, ``(..., 3, 3)``."""
    return rot_y(pitch) @ rot_x(roll)


def tilt_from_accelerometer(accel: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Roll alpha and pitch beta (rad) from accelerometer vectors in camera axes.

    Parameters
    ----------
    accel : (..., 3) array
        Specific force (m/s^2) in camera axes (X right, Y forward, Z up);
        at rest it points up (see the module docstring). Only its direction
        matters.

    Returns
    -------
    roll, pitch : (...) arrays
        ``alpha = atan2(a_y, a_z)`` in (-pi, pi], ``beta = atan2(-a_x,
        hypot(a_y, a_z))`` in [-pi/2, pi/2].

    Raises
    ------
    InputError
        A vector is NaN/inf or of (near) zero length.
    """
    a = as_float_array(accel, "accel", shape_tail=(3,))
    n = np.linalg.norm(a, axis=-1)
    if np.any(n < MIN_ACCEL_NORM_MPS2):
        raise InputError(
            f"accel must be a non-zero vector (gravity direction), got length {float(np.min(n))!r}"
        )
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    return np.arctan2(ay, az), np.arctan2(-ax, np.hypot(ay, az))


def simulate_accelerometer(
    roll: float,
    pitch: float,
    *,
    n: int = 1,
    noise_std_mps2: float = 0.0,
    bias_mps2: ArrayLike = (0.0, 0.0, 0.0),
    gravity_mps2: float = GRAVITY_MPS2,
    rng: np.random.Generator | None = None,
) -> NDArray[np.float64]:
    """Accelerometer samples of a camera at rest with the given tilt, in camera axes.

    Returns ``(n, 3)``: ``R^T (0, 0, g) + bias + noise``, the exact inverse
    of :func:`tilt_from_accelerometer` when noise and bias are zero.
    """
    if n < 1:
        raise InputError(f"n must be >= 1, got {n!r}")
    r = tilt_rotation(roll, pitch)
    a = r.T @ np.array([0.0, 0.0, require_positive(gravity_mps2, "gravity_mps2")])
    out = np.tile(a + as_float_array(bias_mps2, "bias_mps2", shape_tail=(3,)), (n, 1))
    sigma = require_positive(noise_std_mps2, "noise_std_mps2", allow_zero=True)
    if sigma > 0:
        if rng is None:
            raise InputError("simulate_accelerometer needs rng when noise_std_mps2 > 0")
        out = out + rng.normal(0.0, sigma, size=out.shape)
    return out


def rotation_matrix(yaw: float, roll: float, pitch: float) -> NDArray[np.float64]:
    """``R_z(yaw) R_y(pitch) R_x(roll)`` for scalars, (3, 3) (fast scalar path)."""
    ca, sa = math.cos(roll), math.sin(roll)
    cb, sb = math.cos(pitch), math.sin(pitch)
    cp, sp = math.cos(yaw), math.sin(yaw)
    # R_y R_x rows: (cb, sb sa, sb ca), (0, ca, -sa), (-sb, cb sa, cb ca)
    return np.array(
        [
            [cp * cb, cp * sb * sa - sp * ca, cp * sb * ca + sp * sa],
            [sp * cb, sp * sb * sa + cp * ca, sp * sb * ca - cp * sa],
            [-sb, cb * sa, cb * ca],
        ]
    )


def _as_rotation(x: ArrayLike | None, name: str) -> NDArray[np.float64]:
    if x is None:
        return np.eye(3)
    r = as_float_array(x, name)
    if r.shape != (3, 3):
        raise InputError(f"{name} must be a (3, 3) rotation matrix, got shape {r.shape}")
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise InputError(f"{name} must be a proper rotation (R R^T = I, det = +1)")
    return r


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits in the world frame and how it is turned.

    Attributes
    ----------
    position_m : (3,) tuple
        Camera centre in the world frame (m); the mounting translation ``t``.
    yaw_rad : float
        Heading about world +Z (rad); 0 means the optical axis points along
        world +Y when level. The accelerometer cannot see it: calibrate it.
    roll_rad : float
        alpha, about the camera's +X axis (rad; > 0 tilts the view up). When
        an accelerometer is used this is the *initial* value only.
    pitch_rad : float
        beta, about the camera's +Y (optical) axis (rad).
    imu_to_camera : (3, 3) tuple or None
        Rotation taking IMU-axis vectors to camera axes (identity when None).
    """

    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    imu_to_camera: tuple[tuple[float, ...], ...] | None = field(default=None)

    def __post_init__(self) -> None:
        p = as_float_array(self.position_m, "position_m")
        if p.shape != (3,):
            raise InputError(f"position_m must have shape (3,), got {p.shape}")
        object.__setattr__(self, "position_m", tuple(float(x) for x in p))
        for name in ("yaw_rad", "roll_rad", "pitch_rad"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise InputError(f"{name} must be finite, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if self.imu_to_camera is not None:
            r = _as_rotation(self.imu_to_camera, "imu_to_camera")
            object.__setattr__(self, "imu_to_camera", tuple(tuple(map(float, row)) for row in r))

    @classmethod
    def looking_at(
        cls, position_m: ArrayLike, target_m: ArrayLike, *, pitch_rad: float = 0.0
    ) -> CameraMount:
        """A mount at ``position_m`` whose optical axis passes through ``target_m``.

        Solves yaw and roll (alpha) for the given ``pitch_rad`` (beta, the turn
        about the level optical axis; 0 keeps the image horizon level).
        """
        p = as_float_array(position_m, "position_m", shape_tail=(3,))
        f = as_float_array(target_m, "target_m", shape_tail=(3,)) - p
        n = float(np.linalg.norm(f))
        if n < 1e-9:
            raise InputError("target_m must differ from position_m")
        f = f / n
        beta = float(pitch_rad)
        cb = math.cos(beta)
        # R_z(yaw) R_y(beta) R_x(alpha) e_y = R_z(yaw) (sin b sin a, cos a, cos b sin a):
        # the z component fixes alpha, then yaw turns the horizontal part onto f.
        if abs(f[2]) > abs(cb) + 1e-12:
            raise InputError(
                f"target_m cannot be reached with pitch_rad={pitch_rad!r}: "
                f"|sin(elevation)|={abs(f[2]):.3f} > |cos(pitch)|={abs(cb):.3f}"
            )
        sa = max(-1.0, min(1.0, float(f[2]) / cb))
        roll = math.asin(sa)
        gx, gy = math.sin(beta) * sa, math.cos(roll)
        if math.hypot(float(f[0]), float(f[1])) < 1e-12:
            yaw = 0.0
        else:
            yaw = math.atan2(float(f[1]), float(f[0])) - math.atan2(gy, gx)
        yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
        return cls(tuple(p), yaw, roll, beta)

    @property
    def tilt_rotation(self) -> NDArray[np.float64]:
        """``R_y(beta) R_x(alpha)`` (3, 3)."""
        return tilt_rotation(self.roll_rad, self.pitch_rad)

    @property
    def rotation(self) -> NDArray[np.float64]:
        """World-from-camera rotation ``R_z(yaw) R_y(beta) R_x(alpha)`` (3, 3)."""
        return rotation_matrix(self.yaw_rad, self.roll_rad, self.pitch_rad)

    def pose(
        self, roll_rad: float | None = None, pitch_rad: float | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(rotation (3, 3), translation (3,))`` camera -> world, optionally with another tilt."""
        roll = self.roll_rad if roll_rad is None else float(roll_rad)
        pitch = self.pitch_rad if pitch_rad is None else float(pitch_rad)
        return rotation_matrix(self.yaw_rad, roll, pitch), np.array(self.position_m)

    @property
    def translation(self) -> NDArray[np.float64]:
        """Camera centre in the world frame (3,) m."""
        return np.array(self.position_m)

    @property
    def world_from_camera(self) -> NDArray[np.float64]:
        """Homogeneous (4, 4) transform camera -> world."""
        t = np.eye(4)
        t[:3, :3] = self.rotation
        t[:3, 3] = self.position_m
        return t

    def camera_to_world(self, points: ArrayLike) -> NDArray[np.float64]:
        """Camera-frame points ``(..., 3)`` -> world ``(..., 3)`` (NaN propagates)."""
        p = as_float_array(points, "points", shape_tail=(3,), finite=False)
        return p @ self.rotation.T + self.translation

    def world_to_camera(self, points: ArrayLike) -> NDArray[np.float64]:
        """World points ``(..., 3)`` -> camera frame ``(..., 3)`` (NaN propagates)."""
        p = as_float_array(points, "points", shape_tail=(3,), finite=False)
        return (p - self.translation) @ self.rotation

    def with_tilt(self, roll_rad: float, pitch_rad: float) -> CameraMount:
        """The same mount with another roll/pitch (e.g. from the accelerometer)."""
        return replace(self, roll_rad=float(roll_rad), pitch_rad=float(pitch_rad))

    def accel_to_camera(self, accel: ArrayLike) -> NDArray[np.float64]:
        """IMU-axis accelerometer vectors ``(..., 3)`` -> camera axes."""
        a = as_float_array(accel, "accel", shape_tail=(3,))
        if self.imu_to_camera is None:
            return a
        return a @ np.asarray(self.imu_to_camera).T

    def with_accelerometer(self, accel: ArrayLike) -> CameraMount:
        """The mount with roll/pitch taken from one accelerometer vector (IMU axes)."""
        roll, pitch = tilt_from_accelerometer(self.accel_to_camera(accel))
        return self.with_tilt(float(roll), float(pitch))


class TiltEstimator:
    """Low-pass estimate of the gravity direction from accelerometer samples.

    A camera over a workcell is mounted still, so the tilt is the direction
    of the averaged specific force. Samples are blended into an exponential
    moving average of the *unit* vector with time constant
    ``time_constant_s`` (samples taken faster than that average out noise
    and vibration).

    Parameters
    ----------
    time_constant_s : float
        Averaging time constant (s), > 0.
    """

    def __init__(self, time_constant_s: float = 2.0) -> None:
        self.time_constant_s = require_positive(time_constant_s, "time_constant_s")
        self._g: NDArray[np.float64] | None = None
        self._t: float | None = None
        self._warned = False

    def reset(self) -> None:
        """Forget every sample."""
        self._g, self._t = None, None

    @property
    def ready(self) -> bool:
        """True once at least one sample was seen."""
        return self._g is not None

    def update(self, accel: ArrayLike, times_s: ArrayLike | None = None) -> None:
        """Blend in samples ``accel (N, 3)`` or ``(3,)`` in camera axes (m/s^2).

        ``times_s (N,)`` are their timestamps; without them each sample
        counts as ``time_constant_s / 20`` long. A batch is averaged and
        blended in with the weight of the time since the previous batch.
        Zero-length or NaN vectors raise :class:`InputError`.
        """
        a = as_float_array(accel, "accel", shape_tail=(3,)).reshape(-1, 3)
        n = np.linalg.norm(a, axis=1)
        if np.any(n < MIN_ACCEL_NORM_MPS2):
            raise InputError(
                f"accel must be non-zero vectors (gravity direction), got length {n.min()!r}"
            )
        if not self._warned and np.any(np.abs(n / GRAVITY_MPS2 - 1.0) > REST_TOLERANCE):
            logger.warning(
                "accelerometer magnitude %.2f m/s^2 is far from g: the camera is not at rest "
                "or the IMU units are wrong; tilt may be off",
                float(n[np.argmax(np.abs(n - GRAVITY_MPS2))]),
            )
            self._warned = True
        u = a / n[:, None]
        if times_s is not None:
            ts = as_float_array(times_s, "times_s").reshape(-1)
            if ts.shape[0] != a.shape[0]:
                raise InputError(f"times_s must have shape ({a.shape[0]},), got {ts.shape}")
        # The batch (samples since the last frame) is averaged, then blended
        # with the weight of the time it spans.
        mean = u.mean(axis=0)
        if self._g is None:
            self._g = mean
            self._t = None if times_s is None else float(ts[-1])
            return
        if times_s is None or self._t is None:
            dt = u.shape[0] * self.time_constant_s / 20.0
        else:
            dt = max(0.0, float(ts[-1]) - self._t)
        if times_s is not None:
            self._t = float(ts[-1])
        w = 1.0 - math.exp(-dt / self.time_constant_s)
        self._g = (1.0 - w) * self._g + w * mean

    def tilt(self) -> tuple[float, float]:
        """Current ``(roll, pitch)`` (rad). Raises :class:`InputError` before any sample."""
        if self._g is None:
            raise InputError("TiltEstimator has no accelerometer sample yet")
        ax, ay, az = (float(x) for x in self._g)  # a validated average: scalar fast path
        return math.atan2(ay, az), math.atan2(-ax, math.hypot(ay, az))
