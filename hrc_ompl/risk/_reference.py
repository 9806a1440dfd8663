"""Literal reference of the risk field: the triple sum of DESIGN.md, loop by loop.

Slow on purpose (pure Python over i, j, k); the tests compare every fast
backend with it.
"""

from __future__ import annotations

import math

import numpy as np

from hrc_ompl.risk.config import surface_samples


def _phi(d: float, d_th: float) -> float:
    if d < 0.0:
        return 2.0
    if d >= d_th:
        return 0.0
    return math.cos(math.pi * d / (2.0 * d_th))


def _point_segment(p, a, b) -> float:
    ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]]
    den = ab[0] ** 2 + ab[1] ** 2 + ab[2] ** 2
    t = 0.0
    if den > 1e-24:
        t = ((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1] + (p[2] - a[2]) * ab[2]) / den
        t = min(max(t, 0.0), 1.0)
    return math.dist(p, (a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]))


def per_step(caps, rrad, pattern, h, d_th, steps=None, broad=True):
    """``(B, S)`` with ``U_bi = w_i Σ_j Σ_k Φ(d_ijk)`` by explicit loops (``broad`` ignored)."""
    n_b = caps.shape[0]
    n_s, n_k = h.r.shape
    pts = surface_samples(caps, rrad, pattern).reshape(n_b, -1, 3).tolist()
    a, b, r = h.a.tolist(), h.b.tolist(), h.r.tolist()
    out = np.zeros((n_b, n_s))
    for bi in range(n_b):
        for i in range(n_s):  # horizon steps
            if steps is not None and steps[bi] != i:
                continue
            acc = 0.0
            for p in pts[bi]:  # robot surface samples j
                for k in range(n_k):  # human capsules k
                    acc += _phi(_point_segment(p, a[i][k], b[i][k]) - r[i][k], d_th)
            out[bi, i] = h.w[i] * acc
    return out
