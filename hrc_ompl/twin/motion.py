"""The person's motion in the twin: a skeleton clip placed in space and time.

:class:`HumanMotion` turns any ``(T, 15, 3)`` array sampled at ``rate_hz``
(a procedural clip from :mod:`hrc_ompl.forecast.procedural`, a BVH clip
from :mod:`hrc_ompl.forecast.bvh`, or your own array) into a continuous
function of simulated time: linear interpolation between frames, rotated
about the world Z axis by ``yaw_rad`` and shifted by ``offset_m``, starting
at ``start_time_s``. Before the start the person holds the first frame;
after the end the last frame (or the clip loops).

This module is numpy only; the SAPIEN side is :mod:`hrc_ompl.twin.scene`.
The twin is ground truth, so every joint must be known: a clip with NaN
joints (occlusions belong to perception, not to the person) is refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.human import N_JOINTS, check_skeleton

__all__ = ["HumanMotion"]


def _rot_z(yaw: float) -> NDArray[np.float64]:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class HumanMotion:
    """A person's skeleton as a function of simulated time.

    Parameters
    ----------
    positions : (T, 15, 3) array
        Joint positions (m) in the clip's frame, T >= 1, all finite.
    rate_hz : float
        Frame rate of ``positions`` (> 0).
    start_time_s : float
        Simulated time at which frame 0 plays.
    offset_m : (3,) array
        World translation added to the clip after the rotation (m).
    yaw_rad : float
        Rotation of the clip about the world Z axis through the origin (rad),
        applied before ``offset_m``.
    loop : bool
        Repeat the clip instead of holding its last frame.
    name : str
        Label used in contact reports.
    """

    positions: NDArray[np.float64]
    rate_hz: float
    start_time_s: float = 0.0
    offset_m: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = 0.0
    loop: bool = False
    name: str = "person"

    def __post_init__(self) -> None:
        p = check_skeleton(self.positions, "positions")
        if p.ndim != 3 or p.shape[0] < 1:
            raise InputError(f"positions must have shape (T, {N_JOINTS}, 3), T >= 1, got {p.shape}")
        bad = ~np.all(np.isfinite(p), axis=(1, 2))
        if np.any(bad):
            frames = np.nonzero(bad)[0]
            raise InputError(
                f"positions has NaN/inf joints in {frames.size} frame(s), first "
                f"{frames[:5].tolist()}; the twin's person must be fully known "
                "(fill or trim the clip)"
            )
        rate = require_positive(self.rate_hz, "rate_hz")
        if not np.isfinite(self.start_time_s):
            raise InputError(f"start_time_s must be finite, got {self.start_time_s!r}")
        off = as_float_array(self.offset_m, "offset_m")
        if off.shape != (3,):
            raise InputError(f"offset_m must have shape (3,), got {off.shape}")
        if not np.isfinite(self.yaw_rad):
            raise InputError(f"yaw_rad must be finite, got {self.yaw_rad!r}")
        world = p @ _rot_z(float(self.yaw_rad)).T + off
        world.setflags(write=False)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "rate_hz", rate)
        object.__setattr__(self, "offset_m", off)
        object.__setattr__(self, "_world", world)

    @classmethod
    def from_clip(cls, clip, **kwargs) -> HumanMotion:
        """From a :class:`hrc_ompl.forecast.motion.MotionClip` (or anything with
        ``positions`` and ``rate_hz``); ``kwargs`` as in the constructor."""
        kwargs.setdefault("name", getattr(clip, "name", "person"))
        return cls(np.asarray(clip.positions), float(clip.rate_hz), **kwargs)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration_s(self) -> float:
        """Time from the first to the last frame (s)."""
        return (self.n_frames - 1) / self.rate_hz

    @property
    def end_time_s(self) -> float:
        """Simulated time of the last frame (s)."""
        return self.start_time_s + self.duration_s

    @property
    def world_positions(self) -> NDArray[np.float64]:
        """``(T, 15, 3)`` frames in the world frame (read-only)."""
        return self._world

    def _frame_scalar(self, t: float) -> tuple[int, int, float, bool]:
        last = self.n_frames - 1
        if last == 0:
            return 0, 0, 0.0, False
        f = (t - self.start_time_s) * self.rate_hz
        if self.loop:
            f = f % last
            moving = True
        else:
            moving = 0.0 < f < last
            f = min(max(f, 0.0), float(last))
        i0 = min(int(f), last - 1)
        return i0, i0 + 1, f - i0, moving

    def _frame(self, t: ArrayLike) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        if isinstance(t, float | int | np.floating | np.integer):
            t = float(t)
            if not np.isfinite(t):
                raise InputError(f"t contains NaN/inf: {t!r}")
            i0, i1, w, moving = self._frame_scalar(t)
            return np.int64(i0), np.int64(i1), np.float64(w), np.bool_(moving)
        tt = as_float_array(t, "t")
        f = (tt - self.start_time_s) * self.rate_hz
        last = self.n_frames - 1
        if last == 0:
            zeros = np.zeros(tt.shape, dtype=np.int64)
            return zeros, zeros, np.zeros(tt.shape), np.zeros(tt.shape, dtype=bool)
        if self.loop:
            f = np.mod(f, last)
            moving = np.ones(tt.shape, dtype=bool)
        else:
            moving = (f > 0) & (f < last)
            f = np.clip(f, 0.0, last)
        i0 = np.minimum(np.floor(f).astype(np.int64), last - 1)
        return i0, i0 + 1, f - i0, moving

    def interpolate(self, values: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
        """Interpolate any per-frame array ``values (T, ...)`` at times ``t`` like the clip.

        Same time mapping as :meth:`pose` (start time, hold or loop), linear
        between frames; returns ``(*t.shape, ...)``.
        """
        v = np.asarray(values, dtype=np.float64)
        if v.shape[:1] != (self.n_frames,):
            raise InputError(f"values must have {self.n_frames} frames, got shape {v.shape}")
        i0, i1, w, _ = self._frame(t)
        a, b = v[i0], v[i1]
        if np.ndim(w) == 0:
            return a + float(w) * (b - a)
        return a + w.reshape(w.shape + (1,) * (v.ndim - 1)) * (b - a)

    def pose(self, t: ArrayLike) -> NDArray[np.float64]:
        """World joint positions at simulated time(s) ``t``: ``(15, 3)`` or ``(..., 15, 3)``."""
        return self.interpolate(self._world, t)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """World joint velocities (m/s) at ``t``: the slope of the interpolated clip.

        Zero before the start and after the end of a non-looping clip.
        """
        i0, i1, _, moving = self._frame(t)
        v = (self._world[i1] - self._world[i0]) * self.rate_hz
        return np.where(moving[..., None, None], v, 0.0)
