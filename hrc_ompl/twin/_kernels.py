"""Small numba kernels for the twin's per-step work (compiled once, cached on disk).

- :func:`closest_capsule_pair`: the minimum signed distance between two sets
  of capsules, which pair attains it, and where on the two axes. This is the
  twin's ground-truth clearance; tests check it against
  :func:`hrc_ompl.geometry.capsule_distance_matrix`.
- :func:`capsule_actor_poses`: centre and (w, x, y, z) quaternion of a SAPIEN
  capsule (axis = local +x) lying on each segment.
- :func:`box_capsule_distances`: signed distance of one oriented box (the
  carried task object) to each of a set of capsules, and where on each axis.
  The box's signed distance field is convex, so along a segment it is
  minimised exactly by golden-section search (to ~1e-9 of the length).

Segment–segment closest points follow Ericson, *Real-Time Collision
Detection* (2005), §5.1.9, with the degenerate (point) cases handled.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_EPS = 1e-12
_INVPHI = 0.6180339887498949
_GOLDEN_ITERS = 48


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


@njit(cache=True)
def _box_sd_local(p, h):
    """Signed distance of a point ``p (3,)`` in box coordinates to a box of half sizes ``h``."""
    ox = max(abs(p[0]) - h[0], 0.0)
    oy = max(abs(p[1]) - h[1], 0.0)
    oz = max(abs(p[2]) - h[2], 0.0)
    inside = min(max(abs(p[0]) - h[0], max(abs(p[1]) - h[1], abs(p[2]) - h[2])), 0.0)
    return np.sqrt(ox * ox + oy * oy + oz * oz) + inside


@njit(cache=True)
def _to_box(T, p):
    """``R^T (p - c)``: world point ``p (3,)`` in the frame of the pose ``T (4, 4)``."""
    q = np.empty(3)
    for k in range(3):
        q[k] = T[0, k] * (p[0] - T[0, 3]) + T[1, k] * (p[1] - T[1, 3]) + T[2, k] * (p[2] - T[2, 3])
    return q


@njit(cache=True)
def box_capsule_distances(T, h, B, rb):
    """Signed distances of the box ``T (4, 4)``/``h (3,)`` to capsules ``B (M, 2, 3)``/``rb (M,)``.

    ``T`` is the box's world pose, ``h`` its half sizes (m). Returns
    ``(d (M,), t (M,))``: the signed surface distance of each capsule (m,
    negative = overlap) and the axis parameter in [0, 1] of the capsule's
    point closest to the box (``B[j, 0] + t (B[j, 1] - B[j, 0])``).
    """
    m = B.shape[0]
    d = np.empty(m)
    tt = np.empty(m)
    for j in range(m):
        a = _to_box(T, B[j, 0])
        e = _to_box(T, B[j, 1]) - a
        lo = 0.0
        hi = 1.0
        t1 = hi - _INVPHI
        t2 = lo + _INVPHI
        f1 = _box_sd_local(a + t1 * e, h)
        f2 = _box_sd_local(a + t2 * e, h)
        for _ in range(_GOLDEN_ITERS):
            if f1 <= f2:
                hi = t2
                t2 = t1
                f2 = f1
                t1 = hi - _INVPHI * (hi - lo)
                f1 = _box_sd_local(a + t1 * e, h)
            else:
                lo = t1
                t1 = t2
                f1 = f2
                t2 = lo + _INVPHI * (hi - lo)
                f2 = _box_sd_local(a + t2 * e, h)
        best, bt = (f1, t1) if f1 <= f2 else (f2, t2)
        f0 = _box_sd_local(a, h)
        if f0 < best:
            best, bt = f0, 0.0
        fe = _box_sd_local(a + e, h)
        if fe < best:
            best, bt = fe, 1.0
        d[j] = best - rb[j]
        tt[j] = bt
    return d, tt


@njit(cache=True)
def box_point_closest(T, h, p):
    """The point of the box ``T (4, 4)``/``h (3,)`` closest to ``p (3,)`` (``p`` if inside)."""
    q = _to_box(T, p)
    for k in range(3):
        q[k] = min(max(q[k], -h[k]), h[k])
    out = np.empty(3)
    for k in range(3):
        out[k] = T[k, 0] * q[0] + T[k, 1] * q[1] + T[k, 2] * q[2] + T[k, 3]
    return out
