"""Input checks shared by the reference, numba and torch geometry kernels.

Every public kernel runs its arguments through these helpers, so a wrong
shape, a shape mismatch or a NaN gets the same message (naming the argument)
whichever backend is used.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array
from hrc_ompl.errors import InputError

#: Squared segment length (m^2) at or below which a segment is treated as a
#: point. 1e-30 m^2 is a segment 1 femtometre long: treating it as a point
#: changes no distance by more than that, and it keeps ``1 / length^2`` finite.
POINT_EPS_M2 = 1e-30

#: ``|d1 x d2|^2 <= PARALLEL_EPS * |d1|^2 |d2|^2`` (sin^2 of the angle between
#: the segments below 1e-28, i.e. under 1e-14 rad) is treated as parallel.
#: Rounding noise in ``|d1 x d2|^2`` is ~1e-31 of ``|d1|^2 |d2|^2``, so the
#: threshold sits safely above it; any line stationary point then gives the
#: right distance, and above it the stationary point is accurate enough.
PARALLEL_EPS = 1e-28

#: Largest accepted coordinate magnitude (m). Products of four coordinates
#: appear in the kernels; beyond ~1e76 they overflow float64 and could turn
#: into NaN, so inputs are bounded well below that.
MAX_COORD_M = 1e60


def _check_coords(arr: NDArray[np.float64], name: str) -> None:
    """Raise unless every value is finite and within +-MAX_COORD_M (one pass)."""
    # Two reductions, no temporaries; NaN propagates through max/min and fails.
    if arr.size == 0 or (arr.max() <= MAX_COORD_M and arr.min() >= -MAX_COORD_M):
        return
    bad = int(np.count_nonzero(~np.isfinite(arr)))
    if bad:
        raise InputError(f"{name} contains {bad} NaN/inf value(s)")
    raise InputError(
        f"{name} has coordinates beyond +-{MAX_COORD_M:g} m (max {np.abs(arr).max():g})"
    )


def points(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return ``x`` as a finite float64 array of shape ``(..., 3)``."""
    arr = as_float_array(x, name, shape_tail=(3,), finite=False)
    _check_coords(arr, name)
    return arr


def radii(x: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return ``x`` as a finite, non-negative float64 array (any shape)."""
    arr = as_float_array(x, name)
    if np.any(arr < 0):
        raise InputError(f"{name} must be >= 0 (capsule radius in metres), got min {arr.min()!r}")
    return arr


def leading_shape(named: dict[str, tuple[int, ...]]) -> tuple[int, ...]:
    """Broadcast the given leading shapes; raise :class:`InputError` naming them."""
    try:
        return tuple(np.broadcast_shapes(*named.values()))
    except ValueError:
        desc = ", ".join(f"{k} {v}" for k, v in named.items())
        raise InputError(f"leading shapes do not broadcast: {desc}") from None


def segments(x: ArrayLike, name: str) -> tuple[NDArray[np.float64], tuple[int, ...]]:
    """Validate segments ``(..., 2, 3)``; return them as C-contiguous ``(N, 2, 3)``.

    Returns
    -------
    flat : (N, 2, 3) array
        The segments with every leading axis flattened into ``N``.
    lead : tuple of int
        The leading shape (``(N,)`` for an ``(N, 2, 3)`` input).
    """
    arr = as_float_array(x, name, finite=False)
    if arr.ndim < 3 or arr.shape[-2:] != (2, 3):
        raise InputError(
            f"{name} must have shape (N, 2, 3) or (..., 2, 3) (segments x 2 ends x xyz), "
            f"got {arr.shape}"
        )
    _check_coords(arr, name)
    return np.ascontiguousarray(arr.reshape(-1, 2, 3)), tuple(arr.shape[:-2])


def radius_vector(
    x: ArrayLike, name: str, lead: tuple[int, ...], seg_name: str
) -> NDArray[np.float64]:
    """Radii of shape ``lead`` (or a scalar for all), flattened to ``(N,)``."""
    arr = radii(x, name)
    n = int(np.prod(lead))
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != lead:
        raise InputError(f"{name} must have shape {lead} to match {seg_name}, got {arr.shape}")
    return np.ascontiguousarray(arr.reshape(n))
