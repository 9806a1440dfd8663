"""Shared input validation for array arguments at API edges.

Every public batched function calls one of these, so a wrong shape or a NaN
gets the same clear message everywhere.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl.errors import InputError


def as_float_array(
    x: ArrayLike, name: str, *, shape_tail: tuple[int, ...] = (), finite: bool = True
) -> NDArray[np.float64]:
    """Convert ``x`` to float64 and check its trailing shape and finiteness.

    Parameters
    ----------
    x : array-like
        Input values.
    name : str
        Argument name used in error messages.
    shape_tail : tuple of int
        Required trailing dimensions, e.g. ``(6,)`` for joint vectors.
    finite : bool
        Reject NaN and inf when True.
    """
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric, got {type(x).__name__}: {exc}") from exc
    n = len(shape_tail)
    if n and (arr.ndim < n or tuple(arr.shape[arr.ndim - n :]) != tuple(shape_tail)):
        want = "(..., " + ", ".join(map(str, shape_tail)) + ")"
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise InputError(f"{name} contains {bad} NaN/inf value(s)")
    return arr


def as_batch(
    x: ArrayLike, name: str, dim: int, *, finite: bool = True
) -> tuple[NDArray[np.float64], bool]:
    """Return ``x`` as a ``(B, dim)`` float64 array and whether it was a single vector.

    Accepts ``(dim,)`` (returned as ``(1, dim)`` with ``single=True``) or
    ``(B, dim)``; anything else raises :class:`InputError`.
    """
    arr = as_float_array(x, name, finite=False)
    if arr.ndim == 1 and arr.shape[0] == dim:
        arr, single = arr[None, :], True
    elif arr.ndim == 2 and arr.shape[1] == dim:
        single = False
    else:
        raise InputError(f"{name} must have shape ({dim},) or (B, {dim}), got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise InputError(f"{name} contains {bad} NaN/inf value(s)")
    return arr, single


def require_positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """Check a scalar setting is finite and > 0 (or >= 0); return it as float."""
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        rel = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name} must be finite and {rel}, got {value!r}")
    return v
