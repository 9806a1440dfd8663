"""Numba bookkeeping of :func:`hrc_ompl.validity.core.check_segments`.

The batched evaluator calls (collision, risk) stay in Python; everything
between them — interpolating the checked points, choosing the probes, the
coarse and fine points, and the admissible prefix of every segment — runs
here, one compiled call per stage instead of a Python loop over segments.
Each function reproduces the numpy reference
(:func:`~hrc_ompl.validity.core.check_segments_reference`) exactly; the
tests compare the two on random segment sets.

Segments are contiguous ranges of the concatenated point arrays:
segment ``e`` is ``[off[e], off[e + 1])``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi
#: Probe fractions of a long segment (stage 0 of check_segments).
PROBE_FRACTIONS = (0.25, 0.5, 0.75)
#: Segments shorter than this are never probed; batches smaller than
#: PROBE_MIN_BATCH points are checked outright.
PROBE_MIN_COUNT = 8
PROBE_MIN_BATCH = 32


@njit(cache=True)
def _rise(risk, lo, k, stop, prev):
    """First index in ``[k, stop)`` that breaks a strictly rising ramp (``stop`` if none)."""
    for j in range(k, stop):
        u = risk[lo + j]
        if not (u > prev):  # NaN fails too
            return j
        prev = u
    return stop


@njit(cache=True)
def prefix_one(free, risk, lo, n, u0, tau, escape, rise):
    """:func:`~hrc_ompl.validity.core.admissible_prefix` of ``free/risk[lo:lo+n]``."""
    if n == 0:
        return 0
    stop = n
    for i in range(n):
        if not free[lo + i]:
            stop = i
            break
    k = 0
    if not (u0 < tau):
        if not escape:
            return 0
        # escape ramp: strictly decreasing while at or above tau
        prev = u0
        end = stop
        for i in range(stop):
            u = risk[lo + i]
            if u < tau:
                end = i
                break
            if not (u < prev):
                # a V without dipping below tau: the approach ramp may start here
                if not (rise and u > prev):
                    return i
                return _rise(risk, lo, i, stop, prev)
            prev = u
        k = end
    for j in range(k, stop):
        u = risk[lo + j]
        if not (u < tau):
            if not rise:
                return j
            prev = u0 if j == 0 else risk[lo + j - 1]
            return _rise(risk, lo, j, stop, prev)
    return stop


#: ``max_points`` meaning "no cap".
NO_CAP = 1 << 62


@njit(cache=True)
def subdivide(q1, q2, periodic, lever, step_m, cap):
    """Wrapped steps ``d (E, n)``, sub-segment counts ``m (E,)`` and kept points ``keep (E,)``.

    ``d = q2 - q1`` wrapped into [-π, π] on periodic joints; ``m = max(1,
    ceil(Σ_j L_j |d_j| / step_m - 1e-12))`` (:meth:`EdgeResolution.segments`);
    ``keep = min(m, cap)``.
    """
    n_e, n = q1.shape
    d = np.empty((n_e, n))
    m = np.empty(n_e, np.int64)
    keep = np.empty(n_e, np.int64)
    for e in range(n_e):
        motion = 0.0
        for j in range(n):
            x = q2[e, j] - q1[e, j]
            if periodic[j]:
                x = x - TWO_PI * np.round(x / TWO_PI)
            d[e, j] = x
            motion += abs(x) * lever[j]
        k = np.int64(math.ceil(motion / step_m - 1e-12))
        m[e] = max(1, k)
        keep[e] = min(m[e], cap[e])
    return d, m, keep


@njit(cache=True)
def interpolate(q1, q2, d, m, keep, periodic):
    """Checked points of segments ``q1 -> q1 + d`` (``d`` already wrapped).

    Returns ``points (P, n)`` and ``offsets (E+1,)``: ``keep[e]`` points
    ``q1 + (k / m[e]) d`` for ``k = 1..keep[e]``, periodic joints wrapped
    to ``[-π, π)``; a segment kept whole ends exactly at ``wrap(q2)``.
    """
    n_e, n = q1.shape
    off = np.zeros(n_e + 1, np.int64)
    for e in range(n_e):
        off[e + 1] = off[e] + keep[e]
    pts = np.empty((off[n_e], n))
    for e in range(n_e):
        me = m[e]
        for k in range(keep[e]):
            t = (k + 1) / me
            row = off[e] + k
            for j in range(n):
                x = q1[e, j] + t * d[e, j]
                if periodic[j]:
                    x = np.mod(x + math.pi, TWO_PI) - math.pi
                pts[row, j] = x
        if keep[e] == me and keep[e] > 0:
            row = off[e + 1] - 1
            for j in range(n):
                x = q2[e, j]
                if periodic[j]:
                    x = np.mod(x + math.pi, TWO_PI) - math.pi
                pts[row, j] = x
    return pts, off


@njit(cache=True)
def probe_points(counts, off):
    """Stage 0: probe indices of every long segment.

    Returns ``idx (Q,)`` flat point indices, ``seg (S,)`` the probed
    segments and ``start (S+1,)`` each one's range in ``idx``.
    """
    n_e = counts.shape[0]
    n_s = 0
    for e in range(n_e):
        if counts[e] >= PROBE_MIN_COUNT:
            n_s += 1
    seg = np.empty(n_s, np.int64)
    start = np.zeros(n_s + 1, np.int64)
    idx = np.empty(3 * n_s, np.int64)
    s = 0
    q = 0
    for e in range(n_e):
        c = counts[e]
        if c < PROBE_MIN_COUNT:
            continue
        seg[s] = e
        last = -1
        for f in PROBE_FRACTIONS:
            k = np.int64(f * c)
            if k != last:  # np.unique of the sorted fractions
                idx[q] = off[e] + k
                q += 1
                last = k
        s += 1
        start[s] = q
    return idx[:q], seg, start


@njit(cache=True)
def apply_probes(f0, r0, idx, seg, start, off, u0, tau, esc, ris, co, alive, cap):
    """Stage 0 verdicts: drop complete-only segments at a violating probe, cap the others."""
    for s in range(seg.shape[0]):
        e = seg[s]
        lo = start[s]
        n = start[s + 1] - lo
        j = prefix_one(f0, r0, lo, n, u0[e], tau, esc[e], ris[e])
        if j < n:
            if co[e]:
                alive[e] = False
            else:
                cap[e] = idx[lo + j] - off[e]


@njit(cache=True)
def live_points(off, alive, cap):
    """Stage 1: indices of every point of the live segments, up to their caps."""
    n_e = alive.shape[0]
    total = 0
    for e in range(n_e):
        if alive[e]:
            total += cap[e]
    out = np.empty(total, np.int64)
    q = 0
    for e in range(n_e):
        if alive[e]:
            for k in range(cap[e]):
                out[q] = off[e] + k
                q += 1
    return out


@njit(cache=True)
def collision_limits(free, off, alive, cap, co, counts):
    """Points before each segment's first collision (0: dead, or a complete-only cut short)."""
    n_e = alive.shape[0]
    lim = np.zeros(n_e, np.int64)
    for e in range(n_e):
        if not alive[e]:
            continue
        c = cap[e]
        for k in range(cap[e]):
            if not free[off[e] + k]:
                c = k
                break
        lim[e] = c
        if co[e] and c < counts[e]:
            lim[e] = 0
    return lim


@njit(cache=True)
def coarse_points(lim, off, stride, risk):
    """Stage 2: every ``stride``-th point and the last before the cut.

    Returns ``coarse (C,)`` (indices relative to each segment), ``coff
    (E+1,)`` their ranges, and ``need (N,)`` the flat indices whose risk is
    still unknown.
    """
    n_e = lim.shape[0]
    coff = np.zeros(n_e + 1, np.int64)
    for e in range(n_e):
        n = 0
        if lim[e] > 0:
            n = len(range(stride - 1, lim[e], stride))
            if n == 0 or stride - 1 + (n - 1) * stride != lim[e] - 1:
                n += 1
        coff[e + 1] = coff[e] + n
    coarse = np.empty(coff[n_e], np.int64)
    need = np.empty(coff[n_e], np.int64)
    q = 0
    for e in range(n_e):
        c = coff[e]
        if lim[e] == 0:
            continue
        for k in range(stride - 1, lim[e], stride):
            coarse[c] = k
            c += 1
        if c < coff[e + 1]:
            coarse[c] = lim[e] - 1
            c += 1
        for i in range(coff[e], coff[e + 1]):
            p = off[e] + coarse[i]
            if math.isnan(risk[p]):
                need[q] = p
                q += 1
    return coarse, coff, need[:q]


@njit(cache=True)
def fine_points(risk, off, lim, coarse, coff, u0, tau, esc, ris, co, strict, fine):
    """Stage 3: every unknown point before each segment's first coarse violation.

    Sets ``lim[e] = 0`` for a complete-only segment whose coarse points fail.
    Returns the flat indices to evaluate.
    """
    n_e = lim.shape[0]
    n_c = coff[n_e]
    cr = np.empty(n_c)
    ones = np.ones(max(n_c, 1), np.bool_)
    for i in range(n_e):
        for c in range(coff[i], coff[i + 1]):
            cr[c] = risk[off[i] + coarse[c]]
    total = 0
    for e in range(n_e):
        total += lim[e]
    out = np.empty(total, np.int64)
    q = 0
    for e in range(n_e):
        if lim[e] == 0 or (strict[e] and not fine):
            continue
        lo = coff[e]
        n = coff[e + 1] - lo
        j = prefix_one(ones, cr, lo, n, u0[e], tau, esc[e], ris[e])
        if co[e] and j < n:
            lim[e] = 0
            continue
        cut = coarse[lo + j] if j < n else lim[e]
        for k in range(cut):
            p = off[e] + k
            if math.isnan(risk[p]):
                out[q] = p
                q += 1
    return out[:q]


@njit(cache=True)
def prefixes(free, risk, off, lim, u0, tau, esc, ris, strict, fine):
    """Admissible leading points of every segment, from the gathered checks."""
    n_e = lim.shape[0]
    out = np.zeros(n_e, np.int64)
    for e in range(n_e):
        lo = off[e]
        n = lim[e]
        if n == 0:
            continue
        if strict[e] and not fine:
            # judged on the known (coarse) points: up to the last one before a violation
            last_good = -1
            bad = False
            for i in range(n):
                u = risk[lo + i]
                if math.isnan(u):
                    continue
                if u >= tau:
                    bad = True
                    break
                last_good = i
            out[e] = n if not bad else last_good + 1
        else:
            out[e] = prefix_one(free, risk, lo, n, u0[e], tau, esc[e], ris[e])
    return out


_warm = {"done": False}


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel here, once per process.

    Called when a :class:`~hrc_ompl.validity.core.StateEvaluator` is built,
    so that the first compile never lands inside a planner's time limit.
    """
    if _warm["done"]:
        return
    q1 = np.zeros((2, 6))
    q2 = np.full((2, 6), 0.5)
    per = np.ones(6, np.bool_)
    d, m, keep = subdivide(q1, q2, per, np.ones(6), 0.05, np.full(2, NO_CAP, np.int64))
    pts, off = interpolate(q1, q2, d, m, keep, per)
    counts = np.diff(off)
    b = np.ones(2, np.bool_)
    u0 = np.zeros(2)
    idx0, seg, start = probe_points(counts, off)
    f0 = np.ones(len(idx0), np.bool_)
    r0 = np.zeros(len(idx0))
    alive = np.ones(2, np.bool_)
    cap = counts.astype(np.int64)
    apply_probes(f0, r0, idx0, seg, start, off, u0, 1.0, b, ~b, ~b, alive, cap)
    live_points(off, alive, cap)
    free = np.ones(len(pts), np.bool_)
    lim = collision_limits(free, off, alive, cap, ~b, counts)
    risk = np.zeros(len(pts))
    coarse, coff, _ = coarse_points(lim, off, 3, risk)
    fine_points(risk, off, lim, coarse, coff, u0, 1.0, b, ~b, ~b, b, True)
    prefixes(free, risk, off, lim, u0, 1.0, b, ~b, b, True)
    _warm["done"] = True
