"""Small numba kernels for the twin's per-step work (compiled once, cached on disk).

- :func:`closest_capsule_pair`: the minimum signed distance between two sets
  of capsules, which pair attains it, and where on the two axes. This is the
  twin's ground-truth clearance; tests check it against
  :func:`hrc_ompl.geometry.capsule_distance_matrix`.
- :func:`capsule_actor_poses`: centre and (w, x, y, z) quaternion of a SAPIEN
  capsule (axis = local +x) lying on each segment.

Segment–segment closest points follow Ericson, *Real-Time Collision
Detection* (2005), §5.1.9, with the degenerate (point) cases handled.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_EPS = 1e-12


@njit(cache=True)
def _clamp01(x):
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@njit(cache=True)
def _segseg(p0, p1, q0, q1):
    """Squared distance and parameters (s, t) of the closest points of two segments."""
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = d1 @ d1
    e = d2 @ d2
    f = d2 @ r
    if a <= _EPS and e <= _EPS:
        s = 0.0
        t = 0.0
    elif a <= _EPS:
        s = 0.0
        t = _clamp01(f / e)
    else:
        c = d1 @ r
        if e <= _EPS:
            t = 0.0
            s = _clamp01(-c / a)
        else:
            b = d1 @ d2
            denom = a * e - b * b
            s = _clamp01((b * f - c * e) / denom) if denom > _EPS else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = _clamp01(-c / a)
            elif t > 1.0:
                t = 1.0
                s = _clamp01((b - c) / a)
    diff = (p0 + s * d1) - (q0 + t * d2)
    return diff @ diff, s, t


@njit(cache=True)
def closest_capsule_pair(A, ra, B, rb):
    """Closest pair between capsules ``A (N, 2, 3)``/``ra (N,)`` and ``B (M, 2, 3)``/``rb (M,)``.

    Returns ``(distance, i, j, s, t)``: the signed surface distance (m,
    negative = overlap), the indices of the pair and the axis parameters in
    [0, 1] of the closest points (``A[i, 0] + s (A[i, 1] - A[i, 0])``).
    """
    best = np.inf
    bi = -1
    bj = -1
    bs = 0.0
    bt = 0.0
    for i in range(A.shape[0]):
        for j in range(B.shape[0]):
            d2, s, t = _segseg(A[i, 0], A[i, 1], B[j, 0], B[j, 1])
            d = np.sqrt(d2) - ra[i] - rb[j]
            if d < best:
                best = d
                bi = i
                bj = j
                bs = s
                bt = t
    return best, bi, bj, bs, bt


@njit(cache=True)
def capsule_actor_poses(seg):
    """Poses ``(K, 7)`` = centre (3) + quaternion (w, x, y, z) mapping +x onto each segment."""
    k = seg.shape[0]
    out = np.empty((k, 7))
    for i in range(k):
        a = seg[i, 0]
        b = seg[i, 1]
        out[i, 0:3] = 0.5 * (a + b)
        d = b - a
        n = np.sqrt(d @ d)
        if n < 1e-9:
            out[i, 3:7] = (1.0, 0.0, 0.0, 0.0)
            continue
        dx, dy, dz = d[0] / n, d[1] / n, d[2] / n
        w = 1.0 + dx  # quaternion (1 + x·d, x × d) = (1 + dx, 0, -dz, dy)
        if w < 1e-9:  # opposite to +x: 180° about z
            out[i, 3:7] = (0.0, 0.0, 0.0, 1.0)
            continue
        qn = np.sqrt(w * w + dz * dz + dy * dy)
        out[i, 3] = w / qn
        out[i, 4] = 0.0
        out[i, 5] = -dz / qn
        out[i, 6] = dy / qn
    return out
