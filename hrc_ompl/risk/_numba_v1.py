"""The first fused numba kernel of the risk field, kept as a benchmark reference.

``RiskConfig(backend="numba_v1")`` runs it: ``hrc-ompl bench risk`` times it
side by side with the current kernel (:mod:`hrc_ompl.risk._numba`), and the
tests check that both give the same sums. Same mathematics; the current
kernel has tighter culling, a different loop order and threads.

One pass per configuration and robot link:

1. broad phase, per human capsule ``k``: the link's bounding sphere, then
   its axis segment, against ``k``'s bounding sphere over the whole horizon;
   for the survivors, per step ``i``: the link sphere against ``k``'s sphere
   at ``i``, then the exact capsule-capsule distance. Every test is a lower
   bound on the distance from any surface sample of the link to capsule
   ``k``, so a pair it rejects (bound > ``d_th``) has Φ = 0 for every sample;
2. the surviving (capsule, step) pairs are packed into contiguous scratch
   and every surface sample of the link runs over them in a vectorised loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from hrc_ompl.risk._geom import SEG_EPS_M2
from hrc_ompl.risk.config import (
    AXIS_EPS_M,
    FRAME_HINT,
    FRAME_HINT2,
    FRAME_PARALLEL_EPS,
    PHI_OVERLAP,
)

_H1 = (float(FRAME_HINT[0]), float(FRAME_HINT[1]), float(FRAME_HINT[2]))
_H2 = (float(FRAME_HINT2[0]), float(FRAME_HINT2[1]), float(FRAME_HINT2[2]))


#: Least-squares (Chebyshev-node) fit of cos(x) on [0, π/2] in powers of x^2
#: up to x^14: |error| < 1e-14, i.e. far inside the 1e-6 agreement between
#: backends; cheaper than libm cos and vectorisable.
_COS_C = (
    1.000000000000005,
    -0.4999999999999448,
    0.04166666666599825,
    -0.0013888888864552647,
    2.480158322087922e-05,
    -2.7556954822205437e-07,
    2.085885575375812e-09,
    -1.101374547118894e-11,
)
_C0, _C1, _C2, _C3, _C4, _C5, _C6, _C7 = _COS_C

#: Configurations per parallel work item.
_CHUNK = 64

# fastmath (inner Φ loop only) lets LLVM contract multiply-adds and vectorise;
# every input is finite (checked at the API edge), so the no-NaN/no-inf
# assumptions hold there. The control code (which compares with inf) is
# compiled without it.
_FAST = True


@njit(cache=True, inline="always")
def _cos_quarter(x):
    """cos(x) for x in [0, π/2] by a degree-14 polynomial (vectorisable)."""
    x2 = x * x
    return _C0 + x2 * (_C1 + x2 * (_C2 + x2 * (_C3 + x2 * (_C4 + x2 * (
        _C5 + x2 * (_C6 + x2 * _C7))))))  # fmt: skip


@njit(cache=True, inline="always")
def _link_samples(caps, bi, li, r, pattern, sx, sy, sz):
    """Surface samples of link ``li`` of config ``bi`` into ``sx, sy, sz`` ``(P,)``.

    Same construction as :func:`hrc_ompl.risk.config.surface_samples`.
    """
    h1x, h1y, h1z = _H1
    h2x, h2y, h2z = _H2
    ax, ay, az = caps[bi, li, 0, 0], caps[bi, li, 0, 1], caps[bi, li, 0, 2]
    vx = caps[bi, li, 1, 0] - ax
    vy = caps[bi, li, 1, 1] - ay
    vz = caps[bi, li, 1, 2] - az
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    if n > AXIS_EPS_M:
        ux, uy, uz = vx / n, vy / n, vz / n
    else:
        ux, uy, uz = 0.0, 0.0, 1.0
    cx, cy, cz = uy * h1z - uz * h1y, uz * h1x - ux * h1z, ux * h1y - uy * h1x
    n1 = math.sqrt(cx * cx + cy * cy + cz * cz)
    if not n1 > FRAME_PARALLEL_EPS:
        cx, cy, cz = uy * h2z - uz * h2y, uz * h2x - ux * h2z, ux * h2y - uy * h2x
        n1 = math.sqrt(cx * cx + cy * cy + cz * cz)
    e1x, e1y, e1z = cx / n1, cy / n1, cz / n1
    e2x, e2y, e2z = uy * e1z - uz * e1y, uz * e1x - ux * e1z, ux * e1y - uy * e1x
    for pj in range(pattern.shape[0]):
        t, c, s, w = pattern[pj, 0], pattern[pj, 1], pattern[pj, 2], pattern[pj, 3]
        sx[pj] = ax + t * vx + r * (c * e1x + s * e2x + w * ux)
        sy[pj] = ay + t * vy + r * (c * e1y + s * e2y + w * uy)
        sz[pj] = az + t * vz + r * (c * e1z + s * e2z + w * uz)


@njit(cache=True)
def _samples(caps, rrad, pattern, out):
    """All surface samples ``out (B, L*P, 3)`` (for tests and the clearance path)."""
    n_b, n_l = caps.shape[0], caps.shape[1]
    n_p = pattern.shape[0]
    sx, sy, sz = np.empty(n_p), np.empty(n_p), np.empty(n_p)
    for bi in range(n_b):
        for li in range(n_l):
            _link_samples(caps, bi, li, rrad[li], pattern, sx, sy, sz)
            for pj in range(n_p):
                out[bi, li * n_p + pj, 0] = sx[pj]
                out[bi, li * n_p + pj, 1] = sy[pj]
                out[bi, li * n_p + pj, 2] = sz[pj]


@njit(cache=True, inline="always")
def _point_seg_d2(px, py, pz, ax, ay, az, vx, vy, vz):
    """Squared distance from point p to segment a + t v, t in [0, 1]."""
    wx, wy, wz = px - ax, py - ay, pz - az
    den = vx * vx + vy * vy + vz * vz
    t = 0.0
    if den > SEG_EPS_M2:
        t = min(max((wx * vx + wy * vy + wz * vz) / den, 0.0), 1.0)
    ex, ey, ez = wx - t * vx, wy - t * vy, wz - t * vz
    return ex * ex + ey * ey + ez * ez


@njit(cache=True, inline="always")
def _seg_seg_d2(p1x, p1y, p1z, d1x, d1y, d1z, p2x, p2y, p2z, d2x, d2y, d2z):
    """Squared distance between segments p1 + s d1 and p2 + t d2 (s, t in [0, 1])."""
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    s = 0.0
    t = 0.0
    if a > SEG_EPS_M2 and e > SEG_EPS_M2:
        denom = a * e - b * b
        if denom > 1e-12 * a * e:
            s = min(max((b * f - c * e) / denom, 0.0), 1.0)
        t = (b * s + f) / e
        if t < 0.0:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        elif t > 1.0:
            t = 1.0
            s = min(max((b - c) / a, 0.0), 1.0)
    elif a > SEG_EPS_M2:
        s = min(max(-c / a, 0.0), 1.0)
    elif e > SEG_EPS_M2:
        t = min(max(f / e, 0.0), 1.0)
    ex = rx + s * d1x - t * d2x
    ey = ry + s * d1y - t * d2y
    ez = rz + s * d1z - t * d2z
    return ex * ex + ey * ey + ez * ez


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _phi_pairs(qx, qy, qz, pk, m, d_th, scale):
    """Add Φ(sample -> capsule) into ``pk[8, :m]`` for the ``m`` packed pairs.

    Branch-free (selects only), so LLVM vectorises it. ``pk`` rows: axis
    start x, y, z, axis vector x, y, z, 1/|axis|^2, radius, accumulator.
    """
    for i in range(m):
        wx = qx - pk[0, i]
        wy = qy - pk[1, i]
        wz = qz - pk[2, i]
        t = (wx * pk[3, i] + wy * pk[4, i] + wz * pk[5, i]) * pk[6, i]
        t = min(max(t, 0.0), 1.0)
        ex = wx - t * pk[3, i]
        ey = wy - t * pk[4, i]
        ez = wz - t * pk[5, i]
        d = math.sqrt(ex * ex + ey * ey + ez * ez) - pk[7, i]
        v = _cos_quarter(min(max(d, 0.0), d_th) * scale)
        v = v if d < d_th else 0.0
        v = PHI_OVERLAP if d < 0.0 else v
        pk[8, i] += v


@njit(cache=True, fastmath=_FAST)
def _weighted_sum(pk, m):
    """``Σ_i pk[9, i] * pk[8, i]`` (weights times accumulators of the packed pairs)."""
    acc = 0.0
    for i in range(m):
        acc += pk[9, i] * pk[8, i]
    return acc


@njit(cache=True, error_model="numpy")
def _one_config(caps, bi, rrad, pattern, hd, w, hc, hrad, d_th, s_lo, s_hi, broad, out,
                pk, stp, sx, sy, sz, limit):  # fmt: skip
    """Risk of config ``bi`` for steps ``s_lo <= s < s_hi`` into ``out[bi]``.

    Stops after the first link at which the running total reaches ``limit``
    (every term is >= 0, so the partial sum already proves ``U >= limit``);
    ``limit = inf`` computes the full sum. Returns the (partial) total.
    """
    n_l = caps.shape[1]
    n_k = hd.shape[1]
    n_p = pattern.shape[0]
    scale = 0.5 * math.pi / d_th
    for li in range(n_l):
        ax, ay, az = caps[bi, li, 0, 0], caps[bi, li, 0, 1], caps[bi, li, 0, 2]
        bx, by, bz = caps[bi, li, 1, 0], caps[bi, li, 1, 1], caps[bi, li, 1, 2]
        lx, ly, lz = 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz)
        dx, dy, dz = bx - ax, by - ay, bz - az
        lr = 0.5 * math.sqrt(dx * dx + dy * dy + dz * dz) + rrad[li]
        m = 0
        for k in range(n_k):
            if broad:  # link vs the capsule's bounding sphere over the horizon
                gx, gy, gz = lx - hc[k, 0], ly - hc[k, 1], lz - hc[k, 2]
                lim = lr + hrad[k] + d_th
                if gx * gx + gy * gy + gz * gz > lim * lim:
                    continue
                lim = rrad[li] + hrad[k] + d_th
                if _point_seg_d2(hc[k, 0], hc[k, 1], hc[k, 2], ax, ay, az, dx, dy, dz) > lim * lim:
                    continue
            for s in range(s_lo, s_hi):
                if broad:  # ... then vs its sphere at step s, then exactly
                    gx, gy, gz = lx - hd[s, k, 8], ly - hd[s, k, 9], lz - hd[s, k, 10]
                    lim = lr + hd[s, k, 11] + d_th
                    if gx * gx + gy * gy + gz * gz > lim * lim:
                        continue
                    lim = rrad[li] + hd[s, k, 7] + d_th
                    h = hd[s, k]
                    d2 = _seg_seg_d2(ax, ay, az, dx, dy, dz, h[0], h[1], h[2], h[3], h[4], h[5])
                    if d2 > lim * lim:
                        continue
                for c in range(8):
                    pk[c, m] = hd[s, k, c]
                pk[8, m] = 0.0
                stp[m] = s
                m += 1
        if m == 0:
            continue
        _link_samples(caps, bi, li, rrad[li], pattern, sx, sy, sz)
        early = False
        if limit < np.inf:
            done = 0.0
            for s in range(s_lo, s_hi):
                done += out[bi, s]
            for i in range(m):
                pk[9, i] = w[stp[i]]
        for j in range(n_p):
            _phi_pairs(sx[j], sy[j], sz[j], pk, m, d_th, scale)
            if limit < np.inf and _weighted_sum(pk, m) + done >= limit:
                early = True
                break
        for i in range(m):
            out[bi, stp[i]] += w[stp[i]] * pk[8, i]
        if early:
            return limit
    run = 0.0
    for s in range(s_lo, s_hi):
        run += out[bi, s]
    return run


@njit(cache=True)
def _kernel(caps, rrad, pattern, hd, w, hc, hrad, d_th, steps, broad, limit, out, tot):
    """Fused broad phase + Φ sum over all configs (one thread).

    ``hd`` is ``(S, K, 12)`` (see :func:`_human_arrays`). For each link, the
    surviving (capsule, step) pairs are packed into contiguous scratch so
    the inner loop over them is branch-free and SIMD-friendly.
    """
    n_s, n_k = hd.shape[0], hd.shape[1]
    n_p = pattern.shape[0]
    pk = np.empty((10, n_s * n_k))
    stp = np.empty(n_s * n_k, dtype=np.int64)
    sx, sy, sz = np.empty(n_p), np.empty(n_p), np.empty(n_p)
    use_steps = steps.shape[0] > 0
    for bi in range(caps.shape[0]):
        s_lo, s_hi = 0, n_s
        if use_steps:
            s_lo = steps[bi]
            s_hi = s_lo + 1
        tot[bi] = _one_config(caps, bi, rrad, pattern, hd, w, hc, hrad, d_th, s_lo, s_hi,
                              broad, out, pk, stp, sx, sy, sz, limit)  # fmt: skip


@njit(cache=True, parallel=True)
def _kernel_parallel(caps, rrad, pattern, hd, w, hc, hrad, d_th, steps, broad, limit, out, tot):
    """:func:`_kernel` with configs split into chunks over numba threads.

    Each config is computed by one thread in the same order as the serial
    kernel, so the results are bit-identical whatever the thread count.
    """
    n_b = caps.shape[0]
    n_s, n_k = hd.shape[0], hd.shape[1]
    n_p = pattern.shape[0]
    use_steps = steps.shape[0] > 0
    n_chunks = (n_b + _CHUNK - 1) // _CHUNK
    for ci in prange(n_chunks):
        pk = np.empty((10, n_s * n_k))
        stp = np.empty(n_s * n_k, dtype=np.int64)
        sx, sy, sz = np.empty(n_p), np.empty(n_p), np.empty(n_p)
        for bi in range(ci * _CHUNK, min(n_b, (ci + 1) * _CHUNK)):
            s_lo, s_hi = 0, n_s
            if use_steps:
                s_lo = steps[bi]
                s_hi = s_lo + 1
            tot[bi] = _one_config(caps, bi, rrad, pattern, hd, w, hc, hrad, d_th, s_lo, s_hi,
                                  broad, out, pk, stp, sx, sy, sz, limit)  # fmt: skip


#: Batches below this size never use the parallel kernel (thread start-up dominates).
PARALLEL_MIN_BATCH = 4 * _CHUNK


def _run(parallel, *args):
    n_b = args[0].shape[0]
    if parallel and n_b >= PARALLEL_MIN_BATCH:
        _kernel_parallel(*args)
    else:
        _kernel(*args)


def _human_arrays(h):
    """``(S, K, 12)`` packed human data for :func:`_kernel` (cached on ``h``)."""
    cache = getattr(h, "_nb", None)
    if cache is None:
        hu = h.b - h.a
        len2 = np.sum(hu * hu, axis=-1)
        hinv = np.where(len2 > SEG_EPS_M2, 1.0 / np.where(len2 > SEG_EPS_M2, len2, 1.0), 0.0)
        cache = np.ascontiguousarray(
            np.concatenate(
                [h.a, hu, hinv[..., None], h.r[..., None], h.sc, h.sr[..., None]], axis=-1
            )
        )
        object.__setattr__(h, "_nb", cache)
    return cache


_NO_STEPS = np.zeros(0, dtype=np.int64)


def per_step(caps, rrad, pattern, h, d_th, steps=None, broad=True, parallel=False):
    """``(B, S)`` weighted per-step risk (see :func:`hrc_ompl.risk._numpy.per_step`)."""
    hd = _human_arrays(h)
    out = np.zeros((caps.shape[0], h.r.shape[0]))
    tot = np.empty(caps.shape[0])
    st = _NO_STEPS if steps is None else steps
    _run(parallel, caps, rrad, pattern, hd, h.w, h.hc, h.hr, float(d_th), st, bool(broad),
         np.inf, out, tot)  # fmt: skip
    return out


def exceeds(caps, rrad, pattern, h, d_th, limit, broad=True, parallel=False):
    """``(B,)`` bool ``U >= limit``, stopping each config once its partial sum gets there."""
    hd = _human_arrays(h)
    out = np.zeros((caps.shape[0], h.r.shape[0]))
    tot = np.empty(caps.shape[0])
    _run(parallel, caps, rrad, pattern, hd, h.w, h.hc, h.hr, float(d_th), _NO_STEPS,
         bool(broad), float(limit), out, tot)  # fmt: skip
    return tot >= limit
