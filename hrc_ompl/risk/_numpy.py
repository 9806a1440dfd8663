"""Vectorised numpy backend of the risk field (also the reference for shapes)."""

from __future__ import annotations

import numpy as np

from hrc_ompl.risk._geom import point_segment_distance, segment_closest
from hrc_ompl.risk.config import PHI_OVERLAP, surface_samples

#: Elements (configs x samples x capsules) per vectorised block.
_BLOCK = 1 << 20


def _phi(d, d_th):
    out = np.cos((0.5 * np.pi / d_th) * np.clip(d, 0.0, d_th))
    out[d >= d_th] = 0.0
    out[d < 0.0] = PHI_OVERLAP
    return out


def link_spheres(caps, rrad):
    """``(B, L, 3)`` centres and ``(B, L)`` radii of the robot capsules' bounding spheres."""
    a, b = caps[..., 0, :], caps[..., 1, :]
    return 0.5 * (a + b), 0.5 * np.linalg.norm(b - a, axis=-1) + rrad


def per_step(caps, rrad, pattern, h, d_th, steps=None, broad=True):
    """Weighted per-step risk ``(B, S)``.

    caps ``(B, L, 2, 3)``, rrad ``(L,)``, pattern ``(Sp, 4)``, ``h`` the
    field's :class:`~hrc_ompl.risk.field._HumanData`; ``steps`` ``(B,)``
    restricts config ``b`` to step ``steps[b]`` (other entries 0).
    """
    n_b, n_l = caps.shape[:2]
    n_s, n_k = h.r.shape
    out = np.zeros((n_b, n_s))
    chunk = max(1, _BLOCK // max(1, n_l * pattern.shape[0] * n_k))
    for b0 in range(0, n_b, chunk):
        c = caps[b0 : b0 + chunk]
        nb = c.shape[0]
        pts = surface_samples(c, rrad, pattern)  # (nb, L, Sp, 3)
        cen, rad = link_spheres(c, rrad)
        if broad:  # horizon spheres: (nb, L, K)
            gap = np.linalg.norm(cen[:, :, None] - h.hc[None, None], axis=-1) - rad[:, :, None]
            live_h = gap - h.hr[None, None] <= d_th
        for s in range(n_s):
            rows = np.arange(nb) if steps is None else np.flatnonzero(steps[b0 : b0 + chunk] == s)
            if rows.size == 0:
                continue
            ks = np.arange(n_k)
            if broad:
                gap_s = np.linalg.norm(cen[rows][:, :, None] - h.sc[s][None, None], axis=-1)
                live = live_h[rows] & (gap_s - rad[rows][:, :, None] - h.sr[s][None, None] <= d_th)
                ks = np.flatnonzero(live.any(axis=(0, 1)))
                if ks.size == 0:
                    continue
            p = pts[rows].reshape(rows.size, -1, 1, 3)  # (n, J, 1, 3)
            dist = point_segment_distance(p, h.a[s, ks], h.b[s, ks]) - h.r[s, ks]
            out[b0 + rows, s] = h.w[s] * _phi(dist, d_th).sum(axis=(1, 2))
    return out


def closest(caps, rrad, h, steps=None):
    """Closest robot/human capsule pair per config.

    Returns ``(dist (B,), link (B,), capsule (B,), step (B,), p_robot (B,3), p_human (B,3))``
    where the points are on the capsule surfaces (on the axes when overlapping).
    """
    n_b, n_l = caps.shape[:2]
    n_s, n_k = h.r.shape
    best = np.full(n_b, np.inf)
    link = np.zeros(n_b, np.int64)
    cap = np.zeros(n_b, np.int64)
    step = np.zeros(n_b, np.int64)
    pr = np.zeros((n_b, 3))
    ph = np.zeros((n_b, 3))
    for s in range(n_s):
        rows = np.arange(n_b) if steps is None else np.flatnonzero(steps == s)
        if rows.size == 0:
            continue
        ra, rb = caps[rows, :, 0, None], caps[rows, :, 1, None]  # (n, L, 1, 3)
        d, c1, c2 = segment_closest(ra, rb, h.a[s][None, None], h.b[s][None, None])
        sd = d - rrad[None, :, None] - h.r[s][None, None]  # (n, L, K)
        flat = sd.reshape(rows.size, -1)
        arg = np.argmin(flat, axis=1)
        val = flat[np.arange(rows.size), arg]
        better = val < best[rows]
        r_b = rows[better]
        li, ki = np.divmod(arg[better], n_k)
        best[r_b] = val[better]
        link[r_b], cap[r_b], step[r_b] = li, ki, s
        sel = np.flatnonzero(better)
        p1 = c1[sel, li, ki]
        p2 = c2[sel, li, ki]
        v = p2 - p1
        n = np.linalg.norm(v, axis=-1, keepdims=True)
        u = np.where(n > 0, v / np.where(n > 0, n, 1.0), 0.0)
        pr[r_b] = p1 + rrad[li][:, None] * u
        ph[r_b] = p2 - h.r[s, ki][:, None] * u
    return best, link, cap, step, pr, ph
