"""Small distance primitives used by the risk backends (numpy and numba).

Kept here (rather than imported from :mod:`hrc_ompl.geometry`) so that the
risk backends share one set of branches with the fused numba kernel in
:mod:`hrc_ompl.risk._numba`; the formulas are the standard ones
(closest point on a segment by clamped projection; segment-segment closest
points after Ericson, *Real-Time Collision Detection*, §5.1.9).
"""

from __future__ import annotations

import numpy as np

#: Squared length (m^2) below which a segment is treated as a point.
SEG_EPS_M2 = 1e-24


def point_segment_distance(p, a, b):
    """Distance from points to segments; numpy, broadcasting ``(..., 3)`` -> ``(...)``."""
    ab = b - a
    den = np.sum(ab * ab, axis=-1)
    t = np.sum((p - a) * ab, axis=-1) / np.where(den > SEG_EPS_M2, den, 1.0)
    t = np.where(den > SEG_EPS_M2, np.clip(t, 0.0, 1.0), 0.0)
    diff = p - (a + t[..., None] * ab)
    return np.sqrt(np.sum(diff * diff, axis=-1))


def segment_closest(p1, q1, p2, q2):
    """Closest points of segments ``p1q1`` and ``p2q2`` (numpy, broadcasting).

    Returns ``(dist, c1, c2)`` with ``c1`` on the first, ``c2`` on the second.
    """
    p1, q1, p2, q2 = np.broadcast_arrays(p1, q1, p2, q2)
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.sum(d1 * d1, -1)
    e = np.sum(d2 * d2, -1)
    f = np.sum(d2 * r, -1)
    c = np.sum(d1 * r, -1)
    b = np.sum(d1 * d2, -1)
    a_ok, e_ok = a > SEG_EPS_M2, e > SEG_EPS_M2
    a_s, e_s = np.where(a_ok, a, 1.0), np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    gen = a_ok & e_ok
    s_gen = np.where(
        denom > 1e-12 * a * e, np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0), 0, 1), 0.0
    )
    t_gen = (b * s_gen + f) / e_s
    s_lo = np.clip(-c / a_s, 0.0, 1.0)
    s_hi = np.clip((b - c) / a_s, 0.0, 1.0)
    s_g = np.where(t_gen < 0, s_lo, np.where(t_gen > 1, s_hi, s_gen))
    t_g = np.clip(t_gen, 0.0, 1.0)
    # degenerate cases
    s = np.where(gen, s_g, np.where(a_ok, s_lo, 0.0))
    t = np.where(gen, t_g, np.where(e_ok, np.clip(f / e_s, 0.0, 1.0), 0.0))
    t = np.where(a_ok & ~e_ok, 0.0, t)
    c1 = p1 + s[..., None] * d1
    c2 = p2 + t[..., None] * d2
    return np.linalg.norm(c1 - c2, axis=-1), c1, c2
