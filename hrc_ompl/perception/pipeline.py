"""Observation types and the per-frame perception pipeline (lift + IMU tilt + filter).

A :class:`PoseSource` is anything that yields :class:`SkeletonObservation`
(a timestamped ``(15, 3)`` world-frame skeleton with a mask). The three
sources (synthetic camera, recording, MediaPipe) all produce
:class:`RGBDFrame` sensor frames and run them through the same
:class:`PerceptionPipeline`, so a real camera and the twin's synthetic one
share every line of the lifting code.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.human import N_JOINTS, HumanModel
from hrc_ompl.perception.camera import CameraIntrinsics
from hrc_ompl.perception.depth import check_depth_image
from hrc_ompl.perception.filtering import (
    JointFilter,
    KalmanFilterConfig,
    OneEuroFilterConfig,
    make_filter,
)
from hrc_ompl.perception.imu import CameraMount, TiltEstimator
from hrc_ompl.perception.landmarks import check_layout, n_landmarks
from hrc_ompl.perception.lifting import LiftConfig, LiftResult, lift_landmarks

__all__ = [
    "PerceptionConfig",
    "PerceptionPipeline",
    "PoseSource",
    "RGBDFrame",
    "SkeletonObservation",
]

logger = logging.getLogger(__name__)


def _readonly(a: NDArray) -> NDArray:
    a = np.array(a)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class SkeletonObservation:
    """One perceived skeleton.

    Attributes
    ----------
    t : float
        Capture time (s) of the frame it comes from.
    joints : (15, 3) array
        World-frame joint positions (m, Z up), ``hrc_ompl.human.JOINTS``
        order, NaN where ``mask`` is False. Read-only.
    mask : (15,) bool array
        True = observed (finite). Read-only.
    spread : (15,) array or None
        Per-axis standard deviation of each reported joint (m) from the
        filter, NaN where unknown; None without a filter.
    """

    t: float
    joints: NDArray[np.float64]
    mask: NDArray[np.bool_]
    spread: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        t = float(self.t)
        if not np.isfinite(t):
            raise InputError(f"t must be finite (s), got {self.t!r}")
        j = np.asarray(self.joints, dtype=np.float64)
        if j.shape != (N_JOINTS, 3):
            raise InputError(f"joints must have shape ({N_JOINTS}, 3), got {j.shape}")
        m = np.asarray(self.mask, dtype=bool)
        if m.shape != (N_JOINTS,):
            raise InputError(f"mask must have shape ({N_JOINTS},), got {m.shape}")
        if np.any(m & ~np.isfinite(j).all(axis=1)):
            raise InputError("mask is True for a joint that is not finite")
        j = np.where(m[:, None], j, np.nan)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "joints", _readonly(j))
        object.__setattr__(self, "mask", _readonly(m))
        if self.spread is not None:
            s = np.asarray(self.spread, dtype=np.float64)
            if s.shape != (N_JOINTS,):
                raise InputError(f"spread must have shape ({N_JOINTS},), got {s.shape}")
            object.__setattr__(self, "spread", _readonly(np.where(m, s, np.nan)))

    @property
    def n_observed(self) -> int:
        """Number of observed joints."""
        return int(self.mask.sum())


@runtime_checkable
class PoseSource(Protocol):
    """Anything that yields timestamped skeleton observations, in time order."""

    def __iter__(self) -> Iterator[SkeletonObservation]:
        """Yield :class:`SkeletonObservation` objects with increasing ``t``."""
        ...


@dataclass(frozen=True)
class RGBDFrame:
    """One sensor frame after 2-D landmark detection.

    Attributes
    ----------
    t : float
        Capture time (s).
    landmarks_px : (L, 2) array
        Landmark pixels ``(u, v)`` in the depth-registered image; NaN = not detected.
    visibility : (L,) array
        Detector confidence in [0, 1].
    depth : (H, W) array
        Planar depth (m), 0 = no return.
    layout : str
        ``"mediapipe33"`` or ``"joints15"``.
    accel : (N, 3) array or None
        Accelerometer samples since the previous frame, IMU axes (m/s^2).
    accel_t : (N,) array or None
        Their timestamps (s).
    """

    t: float
    landmarks_px: NDArray[np.float64]
    visibility: NDArray[np.float64]
    depth: NDArray[np.float64]
    layout: str = "joints15"
    accel: NDArray[np.float64] | None = None
    accel_t: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        n = n_landmarks(check_layout(self.layout))
        object.__setattr__(self, "t", float(self.t))
        if not np.isfinite(self.t):
            raise InputError(f"frame t must be finite (s), got {self.t!r}")
        uv = as_float_array(self.landmarks_px, "landmarks_px", finite=False)
        if uv.shape != (n, 2):
            raise InputError(
                f"landmarks_px must have shape ({n}, 2) for {self.layout}, got {uv.shape}"
            )
        vis = as_float_array(self.visibility, "visibility", finite=False)
        if vis.shape != (n,):
            raise InputError(f"visibility must have shape ({n},), got {vis.shape}")
        d = np.asarray(self.depth)
        if d.ndim != 2 or d.dtype.kind not in "fiu":
            raise InputError(f"depth must be a numeric (H, W) image, got {d.dtype} {d.shape}")
        object.__setattr__(self, "landmarks_px", uv)
        object.__setattr__(self, "visibility", vis)
        if self.accel is not None:
            a = as_float_array(self.accel, "accel", shape_tail=(3,)).reshape(-1, 3)
            object.__setattr__(self, "accel", a)
            if self.accel_t is not None:
                at = as_float_array(self.accel_t, "accel_t").reshape(-1)
                if at.shape != (a.shape[0],):
                    raise InputError(f"accel_t must have shape ({a.shape[0]},), got {at.shape}")
                object.__setattr__(self, "accel_t", at)


@dataclass(frozen=True)
class PerceptionConfig:
    """Settings of :class:`PerceptionPipeline`.

    Attributes
    ----------
    lift : LiftConfig
    filter : KalmanFilterConfig, OneEuroFilterConfig or None
        Temporal filter (None = raw lifted joints).
    use_imu : bool
        Take roll/pitch from the frames' accelerometer samples (the mount's
        roll/pitch are used until the first sample and when False).
    tilt_time_constant_s : float
        Averaging time constant of the tilt estimate (s).
    """

    lift: LiftConfig = field(default_factory=LiftConfig)
    filter: KalmanFilterConfig | OneEuroFilterConfig | None = field(
        default_factory=KalmanFilterConfig
    )
    use_imu: bool = True
    tilt_time_constant_s: float = 2.0

    def __post_init__(self) -> None:
        require_positive(self.tilt_time_constant_s, "tilt_time_constant_s")
        if self.filter is not None and not isinstance(
            self.filter, KalmanFilterConfig | OneEuroFilterConfig
        ):
            raise InputError(
                "filter must be KalmanFilterConfig, OneEuroFilterConfig or None, "
                f"got {self.filter!r}"
            )


class PerceptionPipeline:
    """Frames in, filtered world-frame skeletons out.

    Parameters
    ----------
    intrinsics : CameraIntrinsics
        Of the depth-registered image the landmarks are in.
    mount : CameraMount
        Camera position and yaw (calibrated); its roll/pitch are the tilt
        until accelerometer samples arrive.
    config : PerceptionConfig, optional
    human : HumanModel, optional
        Capsule radii for the surface correction.

    Attributes
    ----------
    last_lift : LiftResult or None
        Diagnostics of the latest frame (per-joint :class:`JointStatus`).
    timings_s : dict
        Cumulative wall time of ``"lift"`` and ``"filter"`` and the frame count.
    """

    def __init__(
        self,
        intrinsics: CameraIntrinsics,
        mount: CameraMount,
        *,
        config: PerceptionConfig | None = None,
        human: HumanModel | None = None,
    ) -> None:
        if not isinstance(intrinsics, CameraIntrinsics):
            raise InputError(
                f"intrinsics must be CameraIntrinsics, got {type(intrinsics).__name__}"
            )
        if not isinstance(mount, CameraMount):
            raise InputError(f"mount must be CameraMount, got {type(mount).__name__}")
        self.intrinsics = intrinsics
        self.mount = mount
        self.config = config or PerceptionConfig()
        self.human = human or HumanModel()
        self._filter: JointFilter | None = make_filter(self.config.filter)
        self._tilt = TiltEstimator(self.config.tilt_time_constant_s)
        self.last_lift: LiftResult | None = None
        self.timings_s = {"lift": 0.0, "filter": 0.0, "frames": 0}

    def reset(self) -> None:
        """Forget the filter tracks and the tilt estimate."""
        if self._filter is not None:
            self._filter.reset()
        self._tilt.reset()
        self.last_lift = None

    @property
    def current_mount(self) -> CameraMount:
        """The mount with the current tilt estimate applied."""
        if self.config.use_imu and self._tilt.ready:
            return self.mount.with_tilt(*self._tilt.tilt())
        return self.mount

    def _pose(self) -> tuple[NDArray, NDArray]:
        if self.config.use_imu and self._tilt.ready:
            return self.mount.pose(*self._tilt.tilt())
        return self.mount.pose()

    def update_imu(self, accel: ArrayLike, times_s: ArrayLike | None = None) -> None:
        """Feed accelerometer samples ``(N, 3)`` in IMU axes (m/s^2)."""
        self._tilt.update(self.mount.accel_to_camera(accel), times_s)

    def process(self, frame: RGBDFrame) -> SkeletonObservation:
        """Lift and filter one frame.

        Raises
        ------
        InputError
            Depth of the wrong shape, a zero-length accelerometer vector, or
            a frame time not after the previous one (with a filter).
        """
        if not isinstance(frame, RGBDFrame):
            raise InputError(f"frame must be RGBDFrame, got {type(frame).__name__}")
        t0 = time.perf_counter()
        depth = check_depth_image(frame.depth, self.intrinsics)
        if self.config.use_imu and frame.accel is not None and frame.accel.size:
            self.update_imu(frame.accel, frame.accel_t)
        res = lift_landmarks(
            frame.landmarks_px,
            frame.visibility,
            depth,
            self.intrinsics,
            self._pose(),
            layout=frame.layout,
            config=self.config.lift,
            human=self.human,
        )
        t1 = time.perf_counter()
        self.last_lift = res
        if self._filter is None:
            obs = SkeletonObservation(frame.t, res.joints, res.mask)
        else:
            j, m, s = self._filter.update(frame.t, res.joints, res.mask)
            obs = SkeletonObservation(frame.t, j, m, s)
        t2 = time.perf_counter()
        self.timings_s["lift"] += t1 - t0
        self.timings_s["filter"] += t2 - t1
        self.timings_s["frames"] += 1
        return obs
