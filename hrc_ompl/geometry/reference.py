"""Reference distance kernels: plain numpy, written to be read, not to be fast.

These are the ground truth that the numba kernels (:mod:`hrc_ompl.geometry.fast`)
and the torch kernels (:mod:`hrc_ompl.geometry.torch_kernels`) are tested
against. They broadcast over leading axes like numpy ufuncs: every point
argument has shape ``(..., 3)`` (metres, any common frame) and the leading
shapes broadcast together.

Segment-segment distance is solved by enumeration, which is easy to check:
the squared distance ``f(s, t) = |P(s) - Q(t)|^2`` between
``P(s) = p0 + s (p1 - p0)`` and ``Q(t) = q0 + t (q1 - q0)`` is a convex
quadratic on the unit square, so its minimum is either the unconstrained
stationary point of the two infinite lines (when it lies in the square and
the lines are not parallel) or lies on one of the square's four edges, and
each edge is a point-segment problem (``s = 0``: ``p0`` against ``Q``, ...).
We evaluate all five candidates and keep the closest. Every candidate is an
actual pair of points on the two segments, so the answer is never below the
true distance, and it is exact up to rounding. The fast kernels use the
cheaper clamp-and-project algorithm instead (Ericson, *Real-Time Collision
Detection*, 2005, sec. 5.1.9), so the two are independent checks of each
other.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl.geometry import _validate as v

__all__ = [
    "capsule_distance",
    "point_segment_closest",
    "point_segment_distance",
    "segment_segment_closest",
    "segment_segment_distance",
]


def _dot(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.sum(x * y, axis=-1)


def _scalar_or_array(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Return 0-d results as numpy scalars, like a ufunc does."""
    return x[()] if x.ndim == 0 else x


def _closest_param_on_segment(
    p: NDArray[np.float64], a: NDArray[np.float64], d: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Parameter in [0, 1] of the point of segment ``a + t d`` closest to ``p``.

    A zero-length segment (``|d|^2 <= POINT_EPS_M2``) returns ``t = 0``.
    """
    dd = _dot(d, d)
    is_point = dd <= v.POINT_EPS_M2
    t = _dot(p - a, d) / np.where(is_point, 1.0, dd)
    return np.where(is_point, 0.0, np.clip(t, 0.0, 1.0))


def point_segment_closest(
    p: ArrayLike, a: ArrayLike, b: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Distance from points to segments and the closest-point parameter.

    Parameters
    ----------
    p : (..., 3) array
        Query points (m).
    a, b : (..., 3) array
        Segment endpoints (m); leading shapes broadcast with ``p``.

    Returns
    -------
    dist : (...) array
        Euclidean distance (m) from ``p`` to the segment ``[a, b]``.
    t : (...) array
        Parameter in ``[0, 1]`` of the closest point ``a + t (b - a)``
        (0 for a zero-length segment).
    """
    p, a, b = v.points(p, "p"), v.points(a, "a"), v.points(b, "b")
    v.leading_shape({"p": p.shape[:-1], "a": a.shape[:-1], "b": b.shape[:-1]})
    d = b - a
    t = _closest_param_on_segment(p, a, d)
    dist = np.linalg.norm(p - (a + t[..., None] * d), axis=-1)
    return _scalar_or_array(dist), _scalar_or_array(t)


def point_segment_distance(p: ArrayLike, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Euclidean distance (m) from points ``p`` to segments ``[a, b]``.

    Parameters
    ----------
    p, a, b : (..., 3) array
        Points and segment endpoints (m); leading shapes broadcast.

    Returns
    -------
    (...) array
        Distances (m), the broadcast leading shape.
    """
    return point_segment_closest(p, a, b)[0]


def segment_segment_closest(
    p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Closest distance between segments ``[p0, p1]`` and ``[q0, q1]``.

    Parameters
    ----------
    p0, p1 : (..., 3) array
        First segment's endpoints (m).
    q0, q1 : (..., 3) array
        Second segment's endpoints (m). All four leading shapes broadcast.

    Returns
    -------
    dist : (...) array
        Minimum distance (m); 0 where the segments cross or touch.
    s, t : (...) array
        Parameters in ``[0, 1]`` of a closest pair of points,
        ``p0 + s (p1 - p0)`` and ``q0 + t (q1 - q0)``. Where the closest
        pair is not unique (parallel overlapping segments) one of them is
        returned; ``|P(s) - Q(t)| == dist`` always holds.
    """
    p0, p1 = v.points(p0, "p0"), v.points(p1, "p1")
    q0, q1 = v.points(q0, "q0"), v.points(q1, "q1")
    shape = v.leading_shape(
        {"p0": p0.shape[:-1], "p1": p1.shape[:-1], "q0": q0.shape[:-1], "q1": q1.shape[:-1]}
    )
    p0, p1, q0, q1 = (np.broadcast_to(x, (*shape, 3)) for x in (p0, p1, q0, q1))
    d1, d2, w = p1 - p0, q1 - q0, q0 - p0

    # Candidate 0: the stationary point of the two infinite lines. With
    # n = d1 x d2 it is s = ((q0 - p0) x d2) . n / |n|^2 and likewise for t;
    # the cross-product form stays accurate for nearly parallel segments.
    n = np.cross(d1, d2)
    nn = _dot(n, n)
    not_parallel = nn > v.PARALLEL_EPS * _dot(d1, d1) * _dot(d2, d2)
    safe_nn = np.where(not_parallel, nn, 1.0)
    s_in = _dot(np.cross(w, d2), n) / safe_nn
    t_in = _dot(np.cross(w, d1), n) / safe_nn
    interior_ok = not_parallel & (s_in >= 0) & (s_in <= 1) & (t_in >= 0) & (t_in <= 1)

    # Candidates 1-4: the edges of the unit square, each a point-segment problem.
    zeros, ones = np.zeros(shape), np.ones(shape)
    s_cand = np.stack(
        [
            np.clip(s_in, 0.0, 1.0),
            zeros,  # p0 against Q
            ones,  # p1 against Q
            _closest_param_on_segment(q0, p0, d1),  # q0 against P
            _closest_param_on_segment(q1, p0, d1),  # q1 against P
        ],
        axis=-1,
    )
    t_cand = np.stack(
        [
            np.clip(t_in, 0.0, 1.0),
            _closest_param_on_segment(p0, q0, d2),
            _closest_param_on_segment(p1, q0, d2),
            zeros,
            ones,
        ],
        axis=-1,
    )
    # (..., 5, 3): the gap vector P(s) - Q(t) for each candidate.
    gap = (
        p0[..., None, :]
        + s_cand[..., None] * d1[..., None, :]
        - q0[..., None, :]
        - t_cand[..., None] * d2[..., None, :]
    )
    dist_cand = np.linalg.norm(gap, axis=-1)
    dist_cand[..., 0] = np.where(interior_ok, dist_cand[..., 0], np.inf)
    best = np.argmin(dist_cand, axis=-1)[..., None]
    dist = np.take_along_axis(dist_cand, best, axis=-1)[..., 0]
    s = np.take_along_axis(s_cand, best, axis=-1)[..., 0]
    t = np.take_along_axis(t_cand, best, axis=-1)[..., 0]
    return _scalar_or_array(dist), _scalar_or_array(s), _scalar_or_array(t)


def segment_segment_distance(
    p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike
) -> NDArray[np.float64]:
    """Minimum distance (m) between segments ``[p0, p1]`` and ``[q0, q1]``.

    Parameters
    ----------
    p0, p1, q0, q1 : (..., 3) array
        Segment endpoints (m); leading shapes broadcast.

    Returns
    -------
    (...) array
        Distances (m), 0 where the segments cross or touch.
    """
    return segment_segment_closest(p0, p1, q0, q1)[0]


def capsule_distance(
    a0: ArrayLike, a1: ArrayLike, ra: ArrayLike, b0: ArrayLike, b1: ArrayLike, rb: ArrayLike
) -> NDArray[np.float64]:
    """Signed distance (m) between capsules; negative means they overlap.

    A capsule is the set of points within radius ``r`` of a segment, so the
    signed distance is the segment distance minus both radii (the overlap
    depth when negative).

    Parameters
    ----------
    a0, a1 : (..., 3) array
        Axis endpoints of the first capsules (m).
    ra : (...) array or float
        Radii of the first capsules (m, >= 0).
    b0, b1 : (..., 3) array
        Axis endpoints of the second capsules (m).
    rb : (...) array or float
        Radii of the second capsules (m, >= 0). All leading shapes and the
        radius shapes broadcast together.

    Returns
    -------
    (...) array
        ``segment_distance - ra - rb`` (m).
    """
    ra, rb = v.radii(ra, "ra"), v.radii(rb, "rb")
    a0, a1 = v.points(a0, "a0"), v.points(a1, "a1")
    b0, b1 = v.points(b0, "b0"), v.points(b1, "b1")
    v.leading_shape(
        {
            "a0": a0.shape[:-1],
            "a1": a1.shape[:-1],
            "ra": ra.shape,
            "b0": b0.shape[:-1],
            "b1": b1.shape[:-1],
            "rb": rb.shape,
        }
    )
    d = np.asarray(segment_segment_distance(a0, a1, b0, b1))
    return _scalar_or_array(np.asarray(d - ra - rb))
