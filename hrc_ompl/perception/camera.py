"""Pinhole camera model in the paper's frame convention.

Camera frame (DESIGN.md): **+X right, +Y forward (the optical axis, depth),
+Z up**. A pixel ``(u, v)`` (``u`` = column, ``v`` = row, OpenCV-style:
integer coordinates at pixel centres, ``v`` grows downwards) with planar
depth ``D`` (the distance along +Y that depth cameras report, not the ray
length) lifts to

    X = (u - cx) * D / fx,   Y = D,   Z = (cy - v) * D / fy,

and a camera point projects back with ``u = cx + fx X / Y``,
``v = cy - fy Z / Y``. Every function broadcasts over leading axes
(landmarks, frames, images).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array
from hrc_ompl.errors import InputError

__all__ = [
    "CameraIntrinsics",
    "camera_to_pixel",
    "pixel_rays",
    "pixel_to_camera",
]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a (depth-registered) camera.

    Attributes
    ----------
    fx, fy : float
        Focal lengths (pixels), finite and > 0.
    cx, cy : float
        Principal point (pixels), finite.
    width, height : int
        Image size (pixels), >= 1. Depth images are ``(height, width)``.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            v = getattr(self, name)
            try:
                f = float(v)
            except (TypeError, ValueError):
                raise InputError(f"intrinsics {name} must be a number, got {v!r}") from None
            if not math.isfinite(f) or f <= 0.0:
                raise InputError(f"intrinsics {name} must be finite and > 0 (pixels), got {v!r}")
            object.__setattr__(self, name, f)
        for name in ("cx", "cy"):
            v = getattr(self, name)
            try:
                f = float(v)
            except (TypeError, ValueError):
                raise InputError(f"intrinsics {name} must be a number, got {v!r}") from None
            if not math.isfinite(f):
                raise InputError(f"intrinsics {name} must be finite (pixels), got {v!r}")
            object.__setattr__(self, name, f)
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or int(v) < 1:
                raise InputError(f"intrinsics {name} must be an integer >= 1, got {v!r}")
            object.__setattr__(self, name, int(v))

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> CameraIntrinsics:
        """Square-pixel intrinsics with the principal point at the image centre.

        Parameters
        ----------
        width, height : int
            Image size (pixels).
        hfov_deg : float
            Horizontal field of view (degrees), in (0, 180).
        """
        h = float(hfov_deg)
        if not math.isfinite(h) or not 0.0 < h < 180.0:
            raise InputError(f"hfov_deg must be in (0, 180) degrees, got {hfov_deg!r}")
        f = 0.5 * float(width) / math.tan(math.radians(h) / 2.0)
        return cls(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)

    @classmethod
    def from_array(cls, values: ArrayLike) -> CameraIntrinsics:
        """Build from ``[fx, fy, cx, cy, width, height]`` (the recording format)."""
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
        if arr.shape != (6,):
            raise InputError(
                f"intrinsics array must be [fx, fy, cx, cy, width, height], got shape {arr.shape}"
            )
        return cls(
            arr[0], arr[1], arr[2], arr[3], _as_int(arr[4], "width"), _as_int(arr[5], "height")
        )

    def as_array(self) -> NDArray[np.float64]:
        """``(6,)`` array ``[fx, fy, cx, cy, width, height]``."""
        return np.array([self.fx, self.fy, self.cx, self.cy, self.width, self.height], float)

    @property
    def shape(self) -> tuple[int, int]:
        """Image shape ``(height, width)``."""
        return (self.height, self.width)

    def in_image(self, uv: ArrayLike) -> NDArray[np.bool_]:
        """True where ``uv (..., 2)`` rounds to a pixel inside the image (NaN -> False)."""
        p = as_float_array(uv, "uv", shape_tail=(2,), finite=False)
        u, v = p[..., 0], p[..., 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)


def _as_int(x: float, name: str) -> int:
    if not math.isfinite(x) or x != round(x):
        raise InputError(f"intrinsics {name} must be an integer, got {x!r}")
    return int(round(x))


def pixel_to_camera(
    uv: ArrayLike, depth: ArrayLike, intrinsics: CameraIntrinsics
) -> NDArray[np.float64]:
    """Lift pixels with planar depth to camera-frame points.

    Parameters
    ----------
    uv : (..., 2) array
        Pixel coordinates ``(u, v)`` (column, row), pixels.
    depth : (...) array
        Planar depth ``D`` along the optical axis (m). Non-finite or
        non-positive depth gives a NaN point (missing, never a wrong point).
    intrinsics : CameraIntrinsics

    Returns
    -------
    (..., 3) array
        ``(X, Y, Z)`` in the camera frame (m): ``X = (u - cx) D / fx``,
        ``Y = D``, ``Z = (cy - v) D / fy``.
    """
    p = as_float_array(uv, "uv", shape_tail=(2,), finite=False)
    d = np.asarray(depth, dtype=np.float64)
    try:
        shape = np.broadcast_shapes(p.shape[:-1], d.shape)
    except ValueError:
        raise InputError(
            f"depth shape {d.shape} does not broadcast with uv shape {p.shape[:-1]} + (2,)"
        ) from None
    with np.errstate(invalid="ignore"):
        d = np.where(np.isfinite(d) & (d > 0), d, np.nan)
    out = np.empty((*shape, 3))
    out[..., 0] = (p[..., 0] - intrinsics.cx) * d / intrinsics.fx
    out[..., 1] = d
    out[..., 2] = (intrinsics.cy - p[..., 1]) * d / intrinsics.fy
    return out


def camera_to_pixel(
    points: ArrayLike, intrinsics: CameraIntrinsics
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Project camera-frame points to pixels (inverse of :func:`pixel_to_camera`).

    Parameters
    ----------
    points : (..., 3) array
        Camera-frame points (m).
    intrinsics : CameraIntrinsics

    Returns
    -------
    uv : (..., 2) array
        Pixel coordinates; NaN for points at or behind the camera plane
        (``Y <= 0``) or non-finite points.
    depth : (...) array
        Planar depth ``Y`` (m); NaN where ``uv`` is NaN.
    """
    p = as_float_array(points, "points", shape_tail=(3,), finite=False)
    y = p[..., 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(p).all(axis=-1) & (y > 0)
        yy = np.where(ok, y, np.nan)
        uv = np.empty((*p.shape[:-1], 2))
        uv[..., 0] = intrinsics.cx + intrinsics.fx * p[..., 0] / yy
        uv[..., 1] = intrinsics.cy - intrinsics.fy * p[..., 2] / yy
    return uv, yy


def pixel_rays(intrinsics: CameraIntrinsics) -> NDArray[np.float64]:
    """Ray directions of every pixel, scaled so that their Y component is 1.

    Returns ``(height, width, 3)``: ``((u - cx)/fx, 1, (cy - v)/fy)``, so a
    ray point ``t * ray`` has planar depth ``t``.
    """
    v, u = np.mgrid[0 : intrinsics.height, 0 : intrinsics.width].astype(np.float64)
    out = np.empty((intrinsics.height, intrinsics.width, 3))
    out[..., 0] = (u - intrinsics.cx) / intrinsics.fx
    out[..., 1] = 1.0
    out[..., 2] = (intrinsics.cy - v) / intrinsics.fy
    return out
