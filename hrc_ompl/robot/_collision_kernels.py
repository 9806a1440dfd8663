"""Numba kernels: capsule–capsule and capsule–box signed distances for the collision checker.

Signed distance convention: positive = gap (m), negative = overlap. For two
capsules it is ``|closest segment points| − ra − rb``. For a capsule and a
box it is ``min_t sd_box(a + t (b − a)) − r``, where ``sd_box`` is the signed
distance of a point to the box: exact when apart (the Euclidean gap), and
when overlapping minus the depth of the deepest segment point (≤ 0). ``sd_box``
is convex, so its restriction to the segment is a convex function of ``t``,
minimised by golden-section search to ``GOLDEN_ITERS`` steps
(interval 0.618^60 ≈ 3e-13 of the segment).
"""

from __future__ import annotations

import numpy as np
from numba import njit

GOLDEN_ITERS = 60
_INVPHI = 0.6180339887498949
_EPS = 1e-12


@njit(cache=True, inline="always")
def _clamp01(x):
    if x < 0.0:
        return 0.0
    if x > 1.0:
        return 1.0
    return x


@njit(cache=True)
def segseg_dist(p0, p1, q0, q1):
    """Distance between segments ``p0p1`` and ``q0q1`` (3-vectors); parallel/degenerate safe."""
    d1x, d1y, d1z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    d2x, d2y, d2z = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
    rx, ry, rz = p0[0] - q0[0], p0[1] - q0[1], p0[2] - q0[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    if a <= _EPS and e <= _EPS:
        s = 0.0
        t = 0.0
    elif a <= _EPS:
        s = 0.0
        t = _clamp01(f / e)
    else:
        c = d1x * rx + d1y * ry + d1z * rz
        if e <= _EPS:
            t = 0.0
            s = _clamp01(-c / a)
        else:
            b = d1x * d2x + d1y * d2y + d1z * d2z
            den = a * e - b * b
            s = _clamp01((b * f - c * e) / den) if den > _EPS * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = _clamp01(-c / a)
            elif t > 1.0:
                t = 1.0
                s = _clamp01((b - c) / a)
    dx = rx + d1x * s - d2x * t
    dy = ry + d1y * s - d2y * t
    dz = rz + d1z * s - d2z * t
    return np.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, inline="always")
def _sd_box_local(x, y, z, hx, hy, hz):
    dx = abs(x) - hx
    dy = abs(y) - hy
    dz = abs(z) - hz
    ox = max(dx, 0.0)
    oy = max(dy, 0.0)
    oz = max(dz, 0.0)
    inside = min(max(dx, max(dy, dz)), 0.0)
    return np.sqrt(ox * ox + oy * oy + oz * oz) + inside


@njit(cache=True)
def capsule_box_sd(p0, p1, r, R, c, h):
    """Signed distance of capsule (p0p1, r) to box (world rotation R, centre c, half sizes h)."""
    # segment in box coordinates: x = R^T (p - c)
    ax = R[0, 0] * (p0[0] - c[0]) + R[1, 0] * (p0[1] - c[1]) + R[2, 0] * (p0[2] - c[2])
    ay = R[0, 1] * (p0[0] - c[0]) + R[1, 1] * (p0[1] - c[1]) + R[2, 1] * (p0[2] - c[2])
    az = R[0, 2] * (p0[0] - c[0]) + R[1, 2] * (p0[1] - c[1]) + R[2, 2] * (p0[2] - c[2])
    bx = R[0, 0] * (p1[0] - c[0]) + R[1, 0] * (p1[1] - c[1]) + R[2, 0] * (p1[2] - c[2])
    by = R[0, 1] * (p1[0] - c[0]) + R[1, 1] * (p1[1] - c[1]) + R[2, 1] * (p1[2] - c[2])
    bz = R[0, 2] * (p1[0] - c[0]) + R[1, 2] * (p1[1] - c[1]) + R[2, 2] * (p1[2] - c[2])
    dx, dy, dz = bx - ax, by - ay, bz - az
    fa = _sd_box_local(ax, ay, az, h[0], h[1], h[2])
    fb = _sd_box_local(bx, by, bz, h[0], h[1], h[2])
    best = min(fa, fb)
    if dx * dx + dy * dy + dz * dz <= _EPS:
        return best - r
    lo = 0.0
    hi = 1.0
    t1 = hi - _INVPHI * (hi - lo)
    t2 = lo + _INVPHI * (hi - lo)
    f1 = _sd_box_local(ax + t1 * dx, ay + t1 * dy, az + t1 * dz, h[0], h[1], h[2])
    f2 = _sd_box_local(ax + t2 * dx, ay + t2 * dy, az + t2 * dz, h[0], h[1], h[2])
    for _ in range(GOLDEN_ITERS):
        if f1 <= f2:
            hi = t2
            t2 = t1
            f2 = f1
            t1 = hi - _INVPHI * (hi - lo)
            f1 = _sd_box_local(ax + t1 * dx, ay + t1 * dy, az + t1 * dz, h[0], h[1], h[2])
        else:
            lo = t1
            t1 = t2
            f1 = f2
            t2 = lo + _INVPHI * (hi - lo)
            f2 = _sd_box_local(ax + t2 * dx, ay + t2 * dy, az + t2 * dz, h[0], h[1], h[2])
    best = min(best, min(f1, f2))
    return best - r


@njit(cache=True)
def pair_distances(caps, radii, box_R, box_c, box_h, env_pairs, self_pairs, out):
    """Every pair's signed distance: ``out`` (B, P_env + P_self), env pairs first."""
    B = caps.shape[0]
    ne = env_pairs.shape[0]
    ns = self_pairs.shape[0]
    for b in range(B):
        cb = caps[b]
        for p in range(ne):
            i = env_pairs[p, 0]
            j = env_pairs[p, 1]
            out[b, p] = capsule_box_sd(cb[i, 0], cb[i, 1], radii[i], box_R[j], box_c[j], box_h[j])
        for p in range(ns):
            i = self_pairs[p, 0]
            j = self_pairs[p, 1]
            out[b, ne + p] = (
                segseg_dist(cb[i, 0], cb[i, 1], cb[j, 0], cb[j, 1]) - radii[i] - radii[j]
            )


@njit(cache=True, inline="always")
def _seg_mid_bound(p0, p1, R, c, h):
    """A lower bound of min_t sd_box on the segment: sd(mid) − half length (sd is 1-Lipschitz)."""
    mx = 0.5 * (p0[0] + p1[0]) - c[0]
    my = 0.5 * (p0[1] + p1[1]) - c[1]
    mz = 0.5 * (p0[2] + p1[2]) - c[2]
    x = R[0, 0] * mx + R[1, 0] * my + R[2, 0] * mz
    y = R[0, 1] * mx + R[1, 1] * my + R[2, 1] * mz
    z = R[0, 2] * mx + R[1, 2] * my + R[2, 2] * mz
    dx, dy, dz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    return _sd_box_local(x, y, z, h[0], h[1], h[2]) - 0.5 * np.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, inline="always")
def _seg_pair_bound(p0, p1, q0, q1):
    """Lower bound of the segment–segment distance from their bounding spheres."""
    mx = 0.5 * (p0[0] + p1[0] - q0[0] - q1[0])
    my = 0.5 * (p0[1] + p1[1] - q0[1] - q1[1])
    mz = 0.5 * (p0[2] + p1[2] - q0[2] - q1[2])
    ax, ay, az = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    bx, by, bz = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
    return np.sqrt(mx * mx + my * my + mz * mz) - 0.5 * (
        np.sqrt(ax * ax + ay * ay + az * az) + np.sqrt(bx * bx + by * by + bz * bz)
    )


@njit(cache=True)
def min_distance(caps, radii, box_R, box_c, box_h, env_pairs, self_pairs, out):
    """``out[b]`` = min signed distance over all pairs (exact; bounds only skip pairs)."""
    B = caps.shape[0]
    ne = env_pairs.shape[0]
    ns = self_pairs.shape[0]
    for b in range(B):
        cb = caps[b]
        best = np.inf
        for p in range(ns):
            i = self_pairs[p, 0]
            j = self_pairs[p, 1]
            if (
                _seg_pair_bound(cb[i, 0], cb[i, 1], cb[j, 0], cb[j, 1]) - radii[i] - radii[j]
                >= best
            ):
                continue
            d = segseg_dist(cb[i, 0], cb[i, 1], cb[j, 0], cb[j, 1]) - radii[i] - radii[j]
            if d < best:
                best = d
        for p in range(ne):
            i = env_pairs[p, 0]
            j = env_pairs[p, 1]
            if _seg_mid_bound(cb[i, 0], cb[i, 1], box_R[j], box_c[j], box_h[j]) - radii[i] >= best:
                continue
            d = capsule_box_sd(cb[i, 0], cb[i, 1], radii[i], box_R[j], box_c[j], box_h[j])
            if d < best:
                best = d
        out[b] = best


@njit(cache=True)
def any_collision(caps, radii, box_R, box_c, box_h, env_pairs, self_pairs, margin, out):
    """``out[b]`` = True when some pair's signed distance is ``<= margin`` (early exit)."""
    B = caps.shape[0]
    ne = env_pairs.shape[0]
    ns = self_pairs.shape[0]
    for b in range(B):
        cb = caps[b]
        hit = False
        for p in range(ne):
            i = env_pairs[p, 0]
            j = env_pairs[p, 1]
            if _seg_mid_bound(cb[i, 0], cb[i, 1], box_R[j], box_c[j], box_h[j]) - radii[i] > margin:
                continue
            if capsule_box_sd(cb[i, 0], cb[i, 1], radii[i], box_R[j], box_c[j], box_h[j]) <= margin:
                hit = True
                break
        if not hit:
            for p in range(ns):
                i = self_pairs[p, 0]
                j = self_pairs[p, 1]
                rr = radii[i] + radii[j] + margin
                if _seg_pair_bound(cb[i, 0], cb[i, 1], cb[j, 0], cb[j, 1]) > rr:
                    continue
                if segseg_dist(cb[i, 0], cb[i, 1], cb[j, 0], cb[j, 1]) <= rr:
                    hit = True
                    break
        out[b] = hit
