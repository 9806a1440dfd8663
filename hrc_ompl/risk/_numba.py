"""Fused numba kernels of the risk field (the fast default backend).

Per configuration and robot link ``l`` (capsule axis ``a -> b``, radius
``r_l``), a hierarchy of exact culling tests decides which (human capsule
``k``, step ``i``) pairs can contribute at all; only those reach the
per-sample distances:

1. per ``k``, against bounds of ``k`` over the whole horizon: the link's
   bounding sphere against ``k``'s horizon bounding sphere, then against
   ``k``'s *swept capsule* (the segment from its first to its last
   bounding-sphere centre, radius covering every step: tight for a walking
   person);
2. per surviving ``(k, i)``: the link's axis against ``k``'s bounding
   sphere at step ``i``; then the exact capsule-capsule distance
   (segment-segment distance ``- r_l - r_k``), skipped when the distance
   from the link axis to ``k``'s axis centre already proves the pair is
   within reach (it is an upper bound).

Every test is a lower bound on the distance from any surface sample of the
link to capsule ``k``, so a pair it rejects (bound > ``d_th``) has Φ = 0 for
every sample: culling never changes the result (``broad_phase=False``
evaluates every pair; the sums agree to rounding, ~1e-15 relative).

The culling marks, per (capsule ``k``, step ``i``), which links survive.
Then each pair that survives for at least one link runs through two long,
branch-free, SIMD-vectorised loops over the surface samples of its
surviving links (contiguous runs of links, the samples of all links of the
configuration in one structure-of-arrays scratch; the whole arm, 98
samples, when nothing is culled): the squared point-capsule distance in
expanded form (``|p - a|^2 = |p|^2 - 2 p.a + |a|^2`` and the axial
coordinate ``p.v/|v|^2 - a.v/|v|^2`` with every pair constant precomputed,
coordinates relative to a field origin near the people so the expansion
does not lose digits), its square root minus the radius, then Φ with cos
replaced by a 1e-14-accurate polynomial, summed. The pair's sum times
``w_i`` goes to step ``i``; the total is summed pair by pair.

Everything that does not depend on ``q`` (capsule axes, reciprocal squared
lengths, per-step and horizon bounds with ``d_th`` folded in) is packed once
per field (:func:`prepare`). Compiled once (``cache=True``). Batches of at
least :data:`PARALLEL_MIN_BATCH` configurations run over numba's threads
unless ``parallel=False`` (:func:`use_threads`); each configuration is
computed by one thread with the same code, so the results are
bit-identical to the serial kernel.
"""

from __future__ import annotations

import math
import os

import numba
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

#: Configurations per parallel work item.
_CHUNK = 32
#: Batches below this size always run serially (thread wake-up dominates).
PARALLEL_MIN_BATCH = 512
#: ``limit`` meaning "no early exit" (finite: the Φ loop is compiled with fastmath).
_NO_LIMIT = 1.0e300
#: Early exit needs the partial sum to beat the threshold by this relative
#: margin, so the decision always equals ``total >= limit`` (rounding of the
#: partial sums is ~1e-13 relative).
_EXIT_MARGIN = 1e-9

# Per-step human fields, hs[k, field, step].
_AX, _AY, _AZ, _VX, _VY, _VZ, _INV, _R, _SCX, _SCY, _SCZ, _SRT, _RT = range(13)
# Horizon fields per capsule, hk[field, k].
_HCX, _HCY, _HCZ, _HRT, _WAX, _WAY, _WAZ, _WVX, _WVY, _WVZ, _WINV, _WRT = range(12)


def prepare(h, d_th):
    """Pack the q-independent human data of a field for the kernels (cached on ``h``).

    Returns ``hs (K, 13, S)`` per-step data (axis start, axis vector,
    1/|axis|^2, radius, bounding-sphere centre, sphere radius + d_th,
    radius + d_th), ``hk (12, K)`` horizon bounds (horizon sphere centre
    and radius + d_th; swept-capsule axis start, vector, 1/|vector|^2,
    radius + d_th), ``kc (8,)`` the Φ polynomial (:func:`phi_coefficients`),
    ``pr (K * S, 10)`` and ``org (3,)`` the pair records of the distance
    loop (:func:`_pair_records`).
    """
    cache = getattr(h, "_nb3", None)
    if cache is not None and cache[0] == d_th:
        return cache[1:]
    hu = h.b - h.a
    len2 = np.sum(hu * hu, axis=-1)
    ok = len2 > SEG_EPS_M2
    hinv = np.where(ok, 1.0 / np.where(ok, len2, 1.0), 0.0)
    per_step = np.concatenate(
        [h.a, hu, hinv[..., None], h.r[..., None], h.sc, (h.sr + d_th)[..., None],
         (h.r + d_th)[..., None]],
        axis=-1,
    )  # fmt: skip
    hs = np.ascontiguousarray(np.transpose(per_step, (1, 2, 0)))
    # swept capsule: first -> last sphere centre, radius covering every step's sphere
    w0, wv = h.sc[0], h.sc[-1] - h.sc[0]  # (K, 3)
    wl2 = np.sum(wv * wv, axis=-1)
    wok = wl2 > SEG_EPS_M2
    winv = np.where(wok, 1.0 / np.where(wok, wl2, 1.0), 0.0)
    t = np.clip(np.sum((h.sc - w0) * wv, axis=-1) * winv, 0.0, 1.0)  # (S, K)
    off = np.linalg.norm(h.sc - (w0 + t[..., None] * wv), axis=-1)
    rho = (off + h.sr).max(axis=0)
    hk = np.ascontiguousarray(
        np.concatenate(
            [h.hc, (h.hr + d_th)[:, None], w0, wv, winv[:, None], (rho + d_th)[:, None]], axis=1
        ).T
    )
    kc = phi_coefficients(d_th)
    pr, org = _pair_records(h)
    object.__setattr__(h, "_nb3", (d_th, hs, hk, kc, pr, org))
    return hs, hk, kc, pr, org


def _pair_records(h):
    """``(K * S, 10)`` per-(capsule, step) constants of the expanded distance, and the origin.

    Row ``k * S + s``, with ``a`` the axis start relative to ``org`` (the
    mean capsule centre, metres), ``v`` the axis vector and ``inv`` =
    1/|v|^2 (0 for a point): ``-2 a`` (3), ``|a|^2``, ``v inv`` (3),
    ``a.v inv``, ``|v|^2``, radius. For a sample ``p`` (relative to
    ``org``): ``|p - a|^2 = |p|^2 + p.(-2a) + |a|^2`` and the axial
    coordinate ``t = p.(v inv) - a.v inv``.
    """
    org = h.sc.reshape(-1, 3).mean(axis=0)
    a = h.a - org  # (S, K, 3)
    v = h.b - h.a
    len2 = np.sum(v * v, axis=-1)
    ok = len2 > SEG_EPS_M2
    inv = np.where(ok, 1.0 / np.where(ok, len2, 1.0), 0.0)
    vi = v * inv[..., None]
    rec = np.concatenate(
        [-2.0 * a, np.sum(a * a, axis=-1)[..., None], vi, np.sum(a * vi, axis=-1)[..., None],
         len2[..., None], h.r[..., None]],
        axis=-1,
    )  # fmt: skip
    pr = np.ascontiguousarray(np.transpose(rec, (1, 0, 2)).reshape(-1, 10))
    return pr, np.ascontiguousarray(org)


@njit(cache=True, inline="always")
def _clamp01(x):
    return min(max(x, 0.0), 1.0)


@njit(cache=True, inline="always")
def _point_seg_d2(px, py, pz, ax, ay, az, vx, vy, vz, inv):
    """Squared distance from p to segment a + t v (``inv`` = 1/|v|^2, 0 if degenerate)."""
    wx, wy, wz = px - ax, py - ay, pz - az
    t = _clamp01((wx * vx + wy * vy + wz * vz) * inv)
    ex, ey, ez = wx - t * vx, wy - t * vy, wz - t * vz
    return ex * ex + ey * ey + ez * ez


@njit(cache=True, inline="always")
def _seg_seg_d2(p1x, p1y, p1z, d1x, d1y, d1z, inv_a, p2x, p2y, p2z, d2x, d2y, d2z, inv_e):
    """Squared distance of segments p1 + s d1 and p2 + t d2, s, t in [0, 1].

    Ericson's closest-point construction (as :func:`hrc_ompl.risk._geom.segment_closest`)
    with the reciprocal squared lengths ``inv_a``, ``inv_e`` precomputed
    (0 for a degenerate segment), written with selects.
    """
    rx, ry, rz = p1x - p2x, p1y - p2y, p1z - p2z
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    denom = a * e - b * b
    s = 0.0
    if denom > 1e-12 * a * e:
        s = _clamp01((b * f - c * e) / denom)
    t = (b * s + f) * inv_e
    s_lo = _clamp01(-c * inv_a)
    s_hi = _clamp01((b - c) * inv_a)
    s = s_lo if t < 0.0 else (s_hi if t > 1.0 else s)
    t = _clamp01(t)
    if not inv_e > 0.0:  # second segment is a point
        s = s_lo
        t = 0.0
    if not inv_a > 0.0:  # first segment is a point
        s = 0.0
        t = _clamp01(f * inv_e)
    ex = rx + s * d1x - t * d2x
    ey = ry + s * d1y - t * d2y
    ez = rz + s * d1z - t * d2z
    return ex * ex + ey * ey + ez * ez


@njit(cache=True, inline="always")
def _link_samples(caps, bi, li, r, pattern, org, j0, sx, sy, sz, s2):
    """Surface samples of link ``li`` of config ``bi`` into ``sx, sy, sz[j0:j0 + P]``.

    Same construction as :func:`hrc_ompl.risk.config.surface_samples`,
    relative to ``org`` (m); ``s2`` gets the squared norms.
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
        x = ax + t * vx + r * (c * e1x + s * e2x + w * ux) - org[0]
        y = ay + t * vy + r * (c * e1y + s * e2y + w * uy) - org[1]
        z = az + t * vz + r * (c * e1z + s * e2z + w * uz) - org[2]
        sx[j0 + pj] = x
        sy[j0 + pj] = y
        sz[j0 + pj] = z
        s2[j0 + pj] = x * x + y * y + z * z


def phi_coefficients(d_th):
    """``(8,)`` coefficients of Φ(d) = cos(π d / (2 d_th)) as a polynomial in d² on [0, d_th].

    :data:`_COS_C` with the scale folded in (``c_i (π / (2 d_th))^(2 i)``).
    """
    scale2 = (0.5 * math.pi / d_th) ** 2
    return np.array([c * scale2**i for i, c in enumerate(_COS_C)])


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _pair_sum(px, py, pz, p2, n, pr, t, d_th, kc, buf):
    """``Σ_j Φ(d_j)`` over samples ``0 <= j < n`` against pair record ``pr[t]``.

    Two branch-free loops that LLVM vectorises (distances into ``buf``,
    then Φ): the split keeps the register pressure of each loop low. The
    squared distance uses the expanded form of :func:`_pair_records`
    (clamped at 0 against rounding); Φ is the polynomial
    :func:`phi_coefficients` at ``min(d², d_th²)`` (finite for far samples)
    replaced by 0 (``d >= d_th``) or 2 (``d < 0``) with selects. Every
    input is finite (checked at the API edge), so the fastmath
    no-NaN/no-inf assumptions hold. Inlined (numba IR level) into
    :func:`_live_pairs`, which must be compiled with fastmath too (numba
    would compile it with the caller's flags, and strict flags vectorise
    neither loop). The sample arrays start at the run's first sample (an
    offset index ``px[j0 + j]`` vectorises much worse).
    """
    qx, qy, qz, c0 = pr[t, 0], pr[t, 1], pr[t, 2], pr[t, 3]
    vx, vy, vz, c1 = pr[t, 4], pr[t, 5], pr[t, 6], pr[t, 7]
    ll, r = pr[t, 8], pr[t, 9]
    for i in range(n):
        x, y, z = px[i], py[i], pz[i]
        s1 = x * qx + y * qy + z * qz + (p2[i] + c0)
        tr = x * vx + y * vy + z * vz - c1
        tc = min(max(tr, 0.0), 1.0)
        e2 = max(s1 + ll * tc * (tc - 2.0 * tr), 0.0)
        buf[i] = math.sqrt(e2) - r
    k0, k1, k2, k3, k4, k5, k6, k7 = kc[0], kc[1], kc[2], kc[3], kc[4], kc[5], kc[6], kc[7]
    d_th2 = d_th * d_th
    acc = 0.0
    for i in range(n):
        d = buf[i]
        x2 = min(d * d, d_th2)
        v = k0 + x2 * (k1 + x2 * (k2 + x2 * (k3 + x2 * (k4 + x2 * (k5 + x2 * (
            k6 + x2 * k7))))))  # fmt: skip
        v = v if d < d_th else 0.0
        acc += PHI_OVERLAP if d < 0.0 else v
    return acc


@njit(cache=True, error_model="numpy")
def _one_config(caps, bi, rrad, pattern, hs, hk, pr, org, w, d_th, kc, s_lo, s_hi, broad,
                lim_exit, out, kl, live, n_live, used, px, py, pz, p2, buf):  # fmt: skip
    """Risk of config ``bi`` for steps ``s_lo <= s < s_hi``, added into ``out[bi]``.

    Culling marks ``live[k * S + s, l]`` for every (capsule, step, link)
    that can contribute; then each live pair sums Φ over the samples of its
    live links (runs of consecutive links are one loop). Returns ``(run,
    early)``: the running total ``Σ_s out[bi, s]`` (summed pair by pair) and
    whether it stopped because ``run >= lim_exit`` (every term is >= 0, so
    the partial sum already proves the total is at least that).
    """
    n_l = caps.shape[1]
    n_k = hs.shape[0]
    n_s = hs.shape[2]
    n_p = pattern.shape[0]
    for t in range(n_k * n_s):
        n_live[t] = 0
    for li in range(n_l):
        used[li] = False
        ax, ay, az = caps[bi, li, 0, 0], caps[bi, li, 0, 1], caps[bi, li, 0, 2]
        dx = caps[bi, li, 1, 0] - ax
        dy = caps[bi, li, 1, 1] - ay
        dz = caps[bi, li, 1, 2] - az
        lx, ly, lz = ax + 0.5 * dx, ay + 0.5 * dy, az + 0.5 * dz
        rl = rrad[li]
        la = dx * dx + dy * dy + dz * dz
        inv_a = 1.0 / la if la > SEG_EPS_M2 else 0.0
        lr = 0.5 * math.sqrt(la) + rl
        if broad:
            nk = 0
            for k in range(n_k):  # horizon sphere, then swept capsule
                gx, gy, gz = lx - hk[_HCX, k], ly - hk[_HCY, k], lz - hk[_HCZ, k]
                lim = lr + hk[_HRT, k]
                if gx * gx + gy * gy + gz * gz > lim * lim:
                    continue
                lim = lr + hk[_WRT, k]
                d2 = _point_seg_d2(lx, ly, lz, hk[_WAX, k], hk[_WAY, k], hk[_WAZ, k],
                                   hk[_WVX, k], hk[_WVY, k], hk[_WVZ, k], hk[_WINV, k])  # fmt: skip
                if d2 > lim * lim:
                    continue
                kl[nk] = k
                nk += 1
            for ik in range(nk):
                k = kl[ik]
                for s in range(s_lo, s_hi):
                    # link axis vs the capsule's sphere at step s (centre on its axis)
                    g2 = _point_seg_d2(hs[k, _SCX, s], hs[k, _SCY, s], hs[k, _SCZ, s],
                                       ax, ay, az, dx, dy, dz, inv_a)  # fmt: skip
                    lim = rl + hs[k, _SRT, s]
                    if g2 > lim * lim:
                        continue
                    lim = rl + hs[k, _RT, s]
                    if g2 > lim * lim:  # the centre alone does not prove it: exact test
                        d2 = _seg_seg_d2(ax, ay, az, dx, dy, dz, inv_a,
                                         hs[k, _AX, s], hs[k, _AY, s], hs[k, _AZ, s],
                                         hs[k, _VX, s], hs[k, _VY, s], hs[k, _VZ, s],
                                         hs[k, _INV, s])  # fmt: skip
                        if d2 > lim * lim:
                            continue
                    t = k * n_s + s
                    live[t, n_live[t]] = li
                    n_live[t] += 1
                    used[li] = True
        else:
            for k in range(n_k):
                for s in range(s_lo, s_hi):
                    t = k * n_s + s
                    live[t, n_live[t]] = li
                    n_live[t] += 1
            used[li] = True
        if used[li]:
            _link_samples(caps, bi, li, rl, pattern, org, li * n_p, px, py, pz, p2)
    return _live_pairs(px, py, pz, p2, buf, pr, live, n_live, w, d_th, kc, n_k, n_s, n_p, s_lo,
                       s_hi, out, bi, lim_exit)  # fmt: skip


@njit(cache=True, fastmath=True, error_model="numpy")
def _live_pairs(px, py, pz, p2, buf, pr, live, n_live, w, d_th, kc, n_k, n_s, n_p, s_lo, s_hi,
                out, bi, lim_exit):  # fmt: skip
    """Add each live (capsule, step) pair's ``w_s Σ_j Φ`` to ``out[bi, s]`` (:func:`_one_config`).

    One call per configuration (a call per pair would pay numba's
    reference counting of the array arguments every time).
    """
    run = 0.0
    for k in range(n_k):
        for s in range(s_lo, s_hi):
            t = k * n_s + s
            m = n_live[t]
            if m == 0:
                continue
            acc = 0.0
            i = 0
            while i < m:  # runs of consecutive live links
                l0 = live[t, i]
                i += 1
                while i < m and live[t, i] == live[t, i - 1] + 1:
                    i += 1
                n = (live[t, i - 1] + 1 - l0) * n_p
                if l0 == 0:  # (the whole arm when nothing is culled)
                    acc += _pair_sum(px, py, pz, p2, n, pr, t, d_th, kc, buf)
                else:
                    j0 = l0 * n_p
                    acc += _pair_sum(px[j0:], py[j0:], pz[j0:], p2[j0:], n, pr, t, d_th, kc, buf)
            v = w[s] * acc
            out[bi, s] += v
            run += v
            if run >= lim_exit:
                return run, True
    return run, False


@njit(cache=True, inline="always")
def _scratch(n_k, n_s, n_l, n_p):
    kl = np.empty(n_k, dtype=np.int64)
    live = np.empty((n_k * n_s, n_l), dtype=np.int64)
    n_live = np.zeros(n_k * n_s, dtype=np.int64)
    used = np.zeros(n_l, dtype=np.bool_)
    n = n_l * n_p
    px = np.zeros(n)
    py = np.zeros(n)
    pz = np.zeros(n)
    p2 = np.zeros(n)
    buf = np.empty(n)
    return kl, live, n_live, used, px, py, pz, p2, buf


@njit(cache=True)
def _kernel(caps, rrad, pattern, hs, hk, pr, org, w, d_th, kc, steps, broad, lim_exit, out, tot,
            early):  # fmt: skip
    """Serial kernel over all configurations (see :func:`_one_config`)."""
    n_k, _, n_s = hs.shape
    kl, live, n_live, used, px, py, pz, p2, buf = _scratch(n_k, n_s, caps.shape[1],
                                                           pattern.shape[0])  # fmt: skip
    use_steps = steps.shape[0] > 0
    for bi in range(caps.shape[0]):
        s_lo, s_hi = 0, n_s
        if use_steps:
            s_lo = steps[bi]
            s_hi = s_lo + 1
        tot[bi], early[bi] = _one_config(caps, bi, rrad, pattern, hs, hk, pr, org, w, d_th, kc,
                                         s_lo, s_hi, broad, lim_exit, out, kl, live, n_live,
                                         used, px, py, pz, p2, buf)  # fmt: skip


@njit(cache=True, parallel=True)
def _kernel_parallel(caps, rrad, pattern, hs, hk, pr, org, w, d_th, kc, steps, broad, lim_exit,
                     out, tot, early):  # fmt: skip
    """:func:`_kernel` with chunks of configurations spread over numba's threads.

    Each configuration is computed by one thread with the same code as the
    serial kernel, so the results are bit-identical whatever the thread count.
    """
    n_b = caps.shape[0]
    n_k, _, n_s = hs.shape
    use_steps = steps.shape[0] > 0
    n_chunks = (n_b + _CHUNK - 1) // _CHUNK
    for ci in prange(n_chunks):
        kl, live, n_live, used, px, py, pz, p2, buf = _scratch(n_k, n_s, caps.shape[1],
                                                               pattern.shape[0])  # fmt: skip
        for bi in range(ci * _CHUNK, min(n_b, (ci + 1) * _CHUNK)):
            s_lo, s_hi = 0, n_s
            if use_steps:
                s_lo = steps[bi]
                s_hi = s_lo + 1
            tot[bi], early[bi] = _one_config(caps, bi, rrad, pattern, hs, hk, pr, org, w, d_th,
                                             kc, s_lo, s_hi, broad, lim_exit, out, kl, live,
                                             n_live, used, px, py, pz, p2, buf)  # fmt: skip


_NO_STEPS = np.zeros(0, dtype=np.int64)

# GNU OpenMP (numba's "omp" layer) deadlocks in a child forked after its
# worker threads started, so such a child runs serially.
_state = {"threads_used": False, "forked": False}


def _mark_fork_child() -> None:
    from numba.np.ufunc import parallel as _nb_parallel

    started = _state["threads_used"] or bool(getattr(_nb_parallel, "_is_initialized", False))
    _state["forked"] = _state["forked"] or started


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_mark_fork_child)


def use_threads(parallel, n_b):
    """Whether a batch of ``n_b`` configurations runs on numba's threads.

    ``parallel``: True/None (auto) use threads for ``n_b >=``
    :data:`PARALLEL_MIN_BATCH` when numba has more than one thread; False
    never. Never in a process forked after threads were started.
    """
    if parallel is False or n_b < PARALLEL_MIN_BATCH or _state["forked"]:
        return False
    return numba.get_num_threads() > 1


def evaluate(caps, rrad, pattern, h, d_th, steps=None, broad=True, parallel=False, limit=None):
    """Run the kernel: ``(out (B, S), tot (B,), early (B,) bool)``.

    ``out`` is the weighted per-step risk, ``tot`` its total summed pair by
    pair (what :meth:`~hrc_ompl.risk.RiskField.total` returns). With a
    ``limit``, a configuration stops as soon as its partial sum proves
    ``U >= limit`` (``early[b]`` True, ``out[b]``/``tot[b]`` partial); for
    the others ``tot >= limit`` decides.
    """
    d_th = float(d_th)
    hs, hk, kc, pr, org = prepare(h, d_th)
    n_b = caps.shape[0]
    out = np.zeros((n_b, hs.shape[2]))
    tot = np.empty(n_b)
    early = np.empty(n_b, dtype=np.bool_)
    if limit is None:
        lim_exit = _NO_LIMIT
    else:
        lim_exit = float(limit) + _EXIT_MARGIN * max(abs(float(limit)), 1.0)
        lim_exit = min(lim_exit, _NO_LIMIT)
    st = _NO_STEPS if steps is None else steps
    if use_threads(parallel, n_b):
        _state["threads_used"] = True
        fn = _kernel_parallel
    else:
        fn = _kernel
    fn(
        caps,
        rrad,
        pattern,
        hs,
        hk,
        pr,
        org,
        h.w,
        d_th,
        kc,
        st,
        bool(broad),
        lim_exit,
        out,
        tot,
        early,
    )
    return out, tot, early


def per_step(caps, rrad, pattern, h, d_th, steps=None, broad=True, parallel=False):
    """``(B, S)`` weighted per-step risk (see :func:`hrc_ompl.risk._numpy.per_step`)."""
    return evaluate(caps, rrad, pattern, h, d_th, steps, broad, parallel)[0]


def total(caps, rrad, pattern, h, d_th, broad=True, parallel=False):
    """``(B,)`` total risk ``U`` (the per-step sums added pair by pair)."""
    return evaluate(caps, rrad, pattern, h, d_th, None, broad, parallel)[1]


def exceeds(caps, rrad, pattern, h, d_th, limit, broad=True, parallel=False):
    """``(B,)`` bool ``U >= limit`` (same decision as ``total(...) >= limit``), with early exit."""
    _, tot, early = evaluate(caps, rrad, pattern, h, d_th, None, broad, parallel, limit)
    return early | (tot >= limit)


def clearance(caps, rrad, h, steps=None):
    """``(B,)`` min signed capsule distance; numba path of ``_numpy.closest(...)[0]``."""
    out = np.empty(caps.shape[0])
    _clearance(caps, rrad, h.a, h.b, h.r, _NO_STEPS if steps is None else steps, out)
    return out


@njit(cache=True)
def _clearance(caps, rrad, ha, hb, hr, steps, out):
    n_b, n_l = caps.shape[0], caps.shape[1]
    n_s, n_k = hr.shape
    use_steps = steps.shape[0] > 0
    c1 = np.empty(3)
    c2 = np.empty(3)
    for bi in range(n_b):
        s_lo, s_hi = 0, n_s
        if use_steps:
            s_lo = steps[bi]
            s_hi = s_lo + 1
        best = np.inf
        for li in range(n_l):
            for s in range(s_lo, s_hi):
                for k in range(n_k):
                    d = _seg_closest(caps[bi, li, 0], caps[bi, li, 1], ha[s, k], hb[s, k], c1, c2)
                    d -= rrad[li] + hr[s, k]
                    if d < best:
                        best = d
        out[bi] = best


@njit(cache=True)
def _seg_closest(p1, q1, p2, q2, out1, out2):
    """Closest points of two segments (numba scalar; same branches as numpy).

    ``p1, q1, p2, q2`` are ``(3,)`` arrays; writes the closest points to
    ``out1``, ``out2`` and returns the distance.
    """
    d1x, d1y, d1z = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d2x, d2y, d2z = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    rx, ry, rz = p1[0] - p2[0], p1[1] - p2[1], p1[2] - p2[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    c = d1x * rx + d1y * ry + d1z * rz
    b = d1x * d2x + d1y * d2y + d1z * d2z
    a_ok = a > SEG_EPS_M2
    e_ok = e > SEG_EPS_M2
    if a_ok and e_ok:
        denom = a * e - b * b
        s = 0.0
        if denom > 1e-12 * a * e:
            s = min(max((b * f - c * e) / denom, 0.0), 1.0)
        t = (b * s + f) / e
        if t < 0.0:
            t = 0.0
            s = min(max(-c / a, 0.0), 1.0)
        elif t > 1.0:
            t = 1.0
            s = min(max((b - c) / a, 0.0), 1.0)
    elif a_ok:
        t = 0.0
        s = min(max(-c / a, 0.0), 1.0)
    elif e_ok:
        s = 0.0
        t = min(max(f / e, 0.0), 1.0)
    else:
        s = 0.0
        t = 0.0
    out1[0] = p1[0] + s * d1x
    out1[1] = p1[1] + s * d1y
    out1[2] = p1[2] + s * d1z
    out2[0] = p2[0] + t * d2x
    out2[1] = p2[1] + t * d2y
    out2[2] = p2[2] + t * d2z
    dx, dy, dz = out1[0] - out2[0], out1[1] - out2[1], out1[2] - out2[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)
