"""Angle wrapping and joint-limit helpers."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import as_float_array

__all__ = ["clip_to_limits", "within_limits", "wrap_angle"]


def wrap_angle(x: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to ``[-π, π)``: ``(x + π) mod 2π − π`` (DESIGN.md), any shape.

    Used for steering with angular continuity, ``wrap(q2 − q1)`` being the
    shortest signed joint-space step from ``q1`` to ``q2``.
    """
    x = as_float_array(x, "x", finite=False)
    return np.mod(x + np.pi, 2.0 * np.pi) - np.pi


def within_limits(
    q: ArrayLike, lower: ArrayLike, upper: ArrayLike, *, tol: float = 0.0
) -> NDArray[np.bool_]:
    """True where every joint of ``q`` is inside ``[lower − tol, upper + tol]``.

    Parameters
    ----------
    q : (..., n) array
        Configurations (rad). NaN counts as outside.
    lower, upper : (n,) array
        Joint limits (rad).
    tol : float
        Slack added on both sides (rad).

    Returns
    -------
    (...) bool array
    """
    lower = as_float_array(lower, "lower")
    upper = as_float_array(upper, "upper")
    q = as_float_array(q, "q", shape_tail=lower.shape, finite=False)
    return np.all((q >= lower - tol) & (q <= upper + tol), axis=-1)


def clip_to_limits(q: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> NDArray[np.float64]:
    """Clip ``q`` (..., n) into ``[lower, upper]`` joint by joint (a copy)."""
    lower = as_float_array(lower, "lower")
    upper = as_float_array(upper, "upper")
    q = as_float_array(q, "q", shape_tail=lower.shape)
    return np.clip(q, lower, upper)
