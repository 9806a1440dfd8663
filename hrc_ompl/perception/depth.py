"""Robust depth read-out at landmark pixels.

Real depth sensors return zeros (no return), holes (specular or dark
surfaces, IR shadows), noise that grows with distance, and *flying pixels*
at silhouettes: values between the person and the background that belong to
neither. A landmark sits on a limb a few pixels wide, so the pixel under it
can be any of those. The read-out here, per landmark:

1. take the valid pixels (finite, inside ``[min_depth_m, max_depth_m]``) of
   a small window around the rounded landmark pixel;
2. sort them and split them into depth clusters wherever consecutive values
   are more than ``max(cluster_gap_m, cluster_gap_rel * depth)`` apart;
3. return the median of the cluster that holds the landmark's own pixel
   when that cluster holds at least ``min_cluster_fraction`` of the valid
   pixels (a joint centre projects inside its limb's silhouette, so the
   centre pixel is on the limb unless something covers it); otherwise of
   the *nearest* such cluster (the person is in front of the background; a
   few flying pixels or speckles form no such cluster); when at least 5 of
   the centre 3x3 pixels belong to that cluster their median is returned
   instead (less curvature bias on thin limbs far away);
4. with fewer than ``min_valid_px`` valid pixels, retry once with the larger
   ``fallback_window_px`` window (a hole at the joint); failing that, NaN.

An occluder in front of the landmark also forms a near cluster; catching
that is the job of the detector's visibility and of the skeleton
plausibility check in :mod:`hrc_ompl.perception.lifting`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.perception._kernels import readout_kernel
from hrc_ompl.perception.camera import CameraIntrinsics

__all__ = ["DepthReadoutConfig", "check_depth_image", "read_depth"]


@dataclass(frozen=True)
class DepthReadoutConfig:
    """Settings of :func:`read_depth`.

    Attributes
    ----------
    window_px : int
        Odd side of the read-out window (pixels).
    fallback_window_px : int
        Odd side of the window used when the first has too few valid pixels
        (>= ``window_px``).
    min_valid_px : int
        Fewest valid pixels a window needs (>= 1).
    min_depth_m, max_depth_m : float
        Valid depth range (m); outside it a pixel counts as missing.
    cluster_gap_m : float
        Smallest depth jump (m) that separates two clusters.
    cluster_gap_rel : float
        Depth-proportional part of the jump (noise grows with depth).
    min_cluster_fraction : float
        A cluster must hold this fraction of the window's valid pixels, in (0, 1].
    min_cluster_px : int
        ... and at least this many pixels.
    """

    window_px: int = 5
    fallback_window_px: int = 9
    min_valid_px: int = 4
    min_depth_m: float = 0.1
    max_depth_m: float = 10.0
    cluster_gap_m: float = 0.05
    cluster_gap_rel: float = 0.02
    min_cluster_fraction: float = 0.25
    min_cluster_px: int = 3

    def __post_init__(self) -> None:
        for name in ("window_px", "fallback_window_px"):
            v = getattr(self, name)
            if int(v) != v or v < 1 or v % 2 == 0:
                raise InputError(f"{name} must be an odd integer >= 1, got {v!r}")
        if self.fallback_window_px < self.window_px:
            raise InputError(
                f"fallback_window_px ({self.fallback_window_px}) must be >= window_px "
                f"({self.window_px})"
            )
        for name in ("min_valid_px", "min_cluster_px"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise InputError(f"{name} must be an integer >= 1, got {v!r}")
        require_positive(self.min_depth_m, "min_depth_m", allow_zero=True)
        require_positive(self.max_depth_m, "max_depth_m")
        if self.max_depth_m <= self.min_depth_m:
            raise InputError(
                f"max_depth_m ({self.max_depth_m}) must exceed min_depth_m ({self.min_depth_m})"
            )
        require_positive(self.cluster_gap_m, "cluster_gap_m")
        require_positive(self.cluster_gap_rel, "cluster_gap_rel", allow_zero=True)
        f = float(self.min_cluster_fraction)
        if not 0.0 < f <= 1.0:
            raise InputError(f"min_cluster_fraction must be in (0, 1], got {f!r}")


def check_depth_image(
    depth: ArrayLike, intrinsics: CameraIntrinsics, *, depth_scale_m: float | None = None
) -> NDArray[np.float64]:
    """Validate a depth image (or a stack) against the intrinsics; return metres.

    Parameters
    ----------
    depth : (H, W) or (..., H, W) array
        Planar depth: float metres, or integer raw units with ``depth_scale_m``
        (e.g. 0.001 for millimetre uint16 images). 0 and NaN mean "no return".
    intrinsics : CameraIntrinsics
        ``(H, W)`` must equal ``(intrinsics.height, intrinsics.width)``.
    depth_scale_m : float, optional
        Metres per raw unit.

    Raises
    ------
    InputError
        Wrong shape or a non-numeric array.
    """
    arr = np.asarray(depth)
    if arr.dtype.kind not in "fiu":
        raise InputError(f"depth must be a numeric array, got dtype {arr.dtype}")
    if arr.ndim < 2 or arr.shape[-2:] != intrinsics.shape:
        raise InputError(
            f"depth must have shape (..., {intrinsics.height}, {intrinsics.width}) "
            f"(intrinsics height x width), got {arr.shape}"
        )
    out = arr.astype(np.float64, copy=False)
    if depth_scale_m is not None:
        out = out * require_positive(depth_scale_m, "depth_scale_m")
    return out


def read_depth(
    depth: ArrayLike,
    uv: ArrayLike,
    intrinsics: CameraIntrinsics,
    config: DepthReadoutConfig | None = None,
    *,
    active: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Robust planar depth under each landmark.

    Parameters
    ----------
    depth : (H, W) or (F, H, W) array
        Depth image(s) in metres (see :func:`check_depth_image`).
    uv : (L, 2) or (F, L, 2) array
        Landmark pixels ``(u, v)``; NaN or outside the image -> NaN.
    intrinsics : CameraIntrinsics
    config : DepthReadoutConfig, optional
    active : (L,) or (F, L) bool array, optional
        Only these landmarks are read (the rest return NaN).

    Returns
    -------
    (L,) or (F, L) array
        Depth (m) of the landmark's nearest well-supported surface, NaN where
        it cannot be trusted.
    """
    cfg = config or DepthReadoutConfig()
    d = check_depth_image(depth, intrinsics)
    p = as_float_array(uv, "uv", shape_tail=(2,), finite=False)
    single = d.ndim == 2
    if single:
        if p.ndim != 2:
            raise InputError(f"uv must have shape (L, 2) for one depth image, got {p.shape}")
        d, p = d[None], p[None]
    elif d.ndim != 3 or p.ndim != 3 or p.shape[0] != d.shape[0]:
        raise InputError(
            f"depth (F, H, W) needs uv (F, L, 2) with the same F, got {d.shape} and {p.shape}"
        )
    ok = intrinsics.in_image(p)
    if active is not None:
        a = np.asarray(active, dtype=bool)
        if a.shape != p.shape[:-1]:
            a = np.broadcast_to(a, p.shape[:-1])
        ok = ok & a
    out = np.full(p.shape[:-1], np.nan)
    fi, li = np.nonzero(ok)
    if fi.size:
        ui = np.rint(p[fi, li, 0]).astype(np.int64)
        vi = np.rint(p[fi, li, 1]).astype(np.int64)
        est = np.empty(fi.size)
        readout_kernel(
            np.ascontiguousarray(d), fi, ui, vi, cfg.window_px // 2, cfg.fallback_window_px // 2,
            cfg.min_valid_px, cfg.min_depth_m, cfg.max_depth_m, cfg.cluster_gap_m,
            cfg.cluster_gap_rel, cfg.min_cluster_fraction, cfg.min_cluster_px, est,
        )  # fmt: skip
        out[fi, li] = est
    return out[0] if single else out
