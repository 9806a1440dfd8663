"""One compiled call for a whole :func:`~hrc_ompl.validity.core.check_segments`.

The staged check (probes, collision of the live points, coarse risk, fine
risk, admissible prefixes) is the same as the Python driver's, stage for
stage, so its results — which points are evaluated, their flags and risks,
the prefixes — are identical; only the evaluator round trips are gone: the
forward kinematics (:func:`hrc_ompl.robot._fk_kernels.capsules_kernel`), the
collision test (:func:`hrc_ompl.robot._collision_kernels.any_collision`) and
the risk kernel (:func:`hrc_ompl.risk._numba._kernel`) are called from here.

:func:`context` gathers, per evaluator and margin set, the arrays those
kernels need, or returns None when the evaluator is not one this path
reproduces exactly (FCL collision, a non-numba risk backend, more than one
positive margin, a workcell whose margin checker cannot be grown); the
caller then uses the Python driver.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from hrc_ompl.risk import _numba as _risk
from hrc_ompl.robot import _collision_kernels as _col
from hrc_ompl.robot import _fk_kernels as _fk
from hrc_ompl.validity import _segment_kernels as _sk

_NO_STEPS = np.zeros(0, dtype=np.int64)


def context(evaluator, m_pos: float):
    """Kernel arrays for ``evaluator`` with collision margins 0 and ``m_pos``, or None.

    Returns ``(fk, col0, col1, rk)``: ``fk`` the FK arrays, ``col0`` the
    plain collision set (segments with margin <= 0), ``col1`` the set of the
    workcell grown by ``m_pos`` (segments with that margin; ``col0`` again
    when ``m_pos`` is 0), ``rk`` the risk arrays (``has_risk`` False without
    a person; ``unknown`` when the person is unknown: risk is +inf). The
    caller adds ``sel (E,)``, 1 where a segment's margin is positive.
    """
    ck = evaluator.checker
    if getattr(ck, "backend", None) != "numba" or not getattr(evaluator, "_shared_fk", False):
        return None
    grown = ck
    if m_pos > 0.0:
        grown = evaluator._margin_checker(float(m_pos))
        if grown is None or getattr(grown, "backend", None) != "numba":
            return None
    robot = getattr(evaluator, "fk_robot", None) or ck.robot  # the field's, with any payload
    if getattr(robot, "backend", "numba") != "numba":
        return None
    ch = robot.chain
    fk = (robot._cap_order, ch.parent, ch.origin, ch.axis, ch.jtype, ch.qidx, ch.cap_link,
          ch.cap_local)  # fmt: skip
    col0 = (ck.radii, ck._box_R, ck._box_c, ck._box_h, ck.env_pairs, ck.self_pairs)
    col1 = (grown.radii, grown._box_R, grown._box_c, grown._box_h, grown.env_pairs,
            grown.self_pairs)  # fmt: skip
    field = evaluator.field
    if field is None:
        return fk, col0, col1, (False, False) + _empty_risk()
    cfg = getattr(field, "config", None)
    if cfg is None or getattr(cfg, "backend", None) != "numba" or not hasattr(field, "_h"):
        return None
    if field.unknown:
        return fk, col0, col1, (True, True) + _empty_risk()
    d_th = float(cfg.d_th_m)
    hs, hk, kc, pr, org = _risk.prepare(field._h, d_th)
    c = np.ascontiguousarray
    rk = (c(field._rrad, dtype=np.float64), c(field._pattern, dtype=np.float64), hs, hk, pr, org,
          c(field._h.w, dtype=np.float64), d_th, kc, bool(cfg.broad_phase))  # fmt: skip
    return fk, col0, col1, (True, False) + rk


_warm = {"done": False}


def warm_up(evaluator) -> None:
    """Compile (or load from the cache) :func:`check` once per process, outside any time limit.

    Uses ``evaluator``'s robot and workcell with the no-person placeholders,
    whose types equal a real field's, so one signature serves every call.
    """
    if _warm["done"]:
        return
    ctx = context(_NoField(evaluator), 0.0)
    if ctx is None:
        return
    fk, col0, col1, rk = ctx
    sel = np.zeros(2, np.int64)
    pts = np.vstack([np.linspace(0.0, 0.1, 40)[:, None] * np.ones(evaluator.dim)] * 2)
    off = np.array([0, 40, 80], np.int64)
    b = np.ones(2, np.bool_)
    bounded = np.zeros(evaluator.dim, np.bool_)
    lim = np.full(evaluator.dim, np.inf)
    check(pts, off, np.zeros(2), 1.0, b, ~b, ~b, b, True, 3, sel, bounded, -lim, lim, fk, col0,
          col1, rk, False)  # fmt: skip
    _warm["done"] = True


class _NoField:
    """``evaluator`` seen without its field (the warm-up's placeholders)."""

    def __init__(self, evaluator) -> None:
        self.checker = evaluator.checker
        self.fk_robot = evaluator.checker.robot
        self._shared_fk = True
        self._margin_checker = evaluator._margin_checker
        self.field = None


def _empty_risk():
    """Placeholders of the risk arrays' types (one compiled signature with or without a person)."""
    return (np.zeros(1), np.zeros((1, 3)), np.zeros((1, 1, 1)), np.zeros((1, 1)),
            np.zeros((1, 10)), np.zeros(3), np.zeros(1), 1.0, np.zeros(8), True)  # fmt: skip


@njit(cache=True)
def _in_bounds(q, p, bounded, lower, upper):
    for j in range(q.shape[1]):
        x = q[p, j]
        if not math.isfinite(x):
            return False
        if bounded[j] and (x < lower[j] - 1e-12 or x > upper[j] + 1e-12):
            return False
    return True


@njit(cache=True)
def _free(pts, caps, p, sel_e, bounded, lower, upper, col0, col1, one):
    if not _in_bounds(pts, p, bounded, lower, upper):
        return False
    c = col0 if sel_e == 0 else col1
    _col.any_collision(caps[p : p + 1], c[0], c[1], c[2], c[3], c[4], c[5], 0.0, one)
    return not one[0]


#: Configurations per thread work item of the threaded risk evaluation.
_PAR_CHUNK = 4
#: Risk batches smaller than this stay on one thread.
PAR_MIN_BATCH = 8


@njit(cache=True, parallel=True)
def _risk_parallel(sub, rrad, pattern, hs, hk, pr, org, w, d_th, kc, broad, tot):
    """``tot[b]`` = U of ``sub[b]``, small chunks over numba's threads (bit-identical to serial)."""
    n = sub.shape[0]
    n_k, _, n_s = hs.shape
    out = np.zeros((n, n_s))
    early = np.empty(n, dtype=np.bool_)
    n_chunks = (n + _PAR_CHUNK - 1) // _PAR_CHUNK
    for ci in prange(n_chunks):
        kl, live, n_live, used, px, py, pz, p2, buf = _risk._scratch(n_k, n_s, sub.shape[1],
                                                                     pattern.shape[0])  # fmt: skip
        for bi in range(ci * _PAR_CHUNK, min(n, (ci + 1) * _PAR_CHUNK)):
            tot[bi], early[bi] = _risk._one_config(sub, bi, rrad, pattern, hs, hk, pr, org, w,
                                                   d_th, kc, 0, n_s, broad, _risk._NO_LIMIT,
                                                   out, kl, live, n_live, used, px, py, pz, p2,
                                                   buf)  # fmt: skip


@njit(cache=True)
def _risk_of(caps, idx, rk, risk_out, dst, par):
    """Risk of ``caps[idx]`` into ``risk_out[dst]`` (one kernel call; threaded when ``par``)."""
    n = idx.shape[0]
    if n == 0:
        return
    has_risk, unknown = rk[0], rk[1]
    if not has_risk:
        for q in range(n):
            risk_out[dst[q]] = 0.0
        return
    if unknown:
        for q in range(n):
            risk_out[dst[q]] = np.inf
        return
    sub = np.empty((n, caps.shape[1], 2, 3))
    for q in range(n):
        sub[q] = caps[idx[q]]
    rrad, pattern, hs, hk, pr, org, w, d_th, kc, broad = rk[2:]
    tot = np.empty(n)
    if par and n >= PAR_MIN_BATCH:
        _risk_parallel(sub, rrad, pattern, hs, hk, pr, org, w, d_th, kc, broad, tot)
    else:
        out = np.zeros((n, hs.shape[2]))
        early = np.empty(n, dtype=np.bool_)
        _risk._kernel(sub, rrad, pattern, hs, hk, pr, org, w, d_th, kc, _NO_STEPS, broad,
                      _risk._NO_LIMIT, out, tot, early)  # fmt: skip
    for q in range(n):
        risk_out[dst[q]] = tot[q]


@njit(cache=True)
def check(pts, off, u0, tau, esc, ris, co, strict, fine, stride, sel, bounded, lower, upper,
          fk, col0, col1, rk, par):  # fmt: skip
    """All stages of a segment check; returns ``(free, risk, prefix, n_risk)``.

    ``par``: evaluate risk batches over numba's threads (same results).
    """
    n_e = off.shape[0] - 1
    n_p = off[n_e]
    n_l = fk[6].shape[0]
    caps = np.empty((n_p, n_l, 2, 3))
    if n_p:
        _fk.capsules_kernel(pts, fk[0], fk[1], fk[2], fk[3], fk[4], fk[5], fk[6], fk[7], caps)
    counts = np.empty(n_e, np.int64)
    for e in range(n_e):
        counts[e] = off[e + 1] - off[e]
    free = np.ones(n_p, np.bool_)
    risk = np.full(n_p, np.nan)
    alive = np.ones(n_e, np.bool_)
    cap = counts.copy()
    one = np.empty(1, np.bool_)
    n_risk = 0
    # stage 0: probes
    if n_p >= _sk.PROBE_MIN_BATCH:
        idx0, pseg, pstart = _sk.probe_points(counts, off)
        n0 = idx0.shape[0]
        if n0:
            f0 = np.empty(n0, np.bool_)
            for s in range(pseg.shape[0]):
                e = pseg[s]
                for q in range(pstart[s], pstart[s + 1]):
                    f0[q] = _free(pts, caps, idx0[q], sel[e], bounded, lower, upper, col0, col1,
                                  one)  # fmt: skip
            r0 = np.full(n0, np.inf)
            nf = 0
            for q in range(n0):
                if f0[q]:
                    nf += 1
            sub = np.empty(nf, np.int64)
            dst = np.empty(nf, np.int64)
            k = 0
            for q in range(n0):
                if f0[q]:
                    sub[k] = idx0[q]
                    dst[k] = q
                    k += 1
            _risk_of(caps, sub, rk, r0, dst, par)
            n_risk += nf
            for q in range(n0):
                free[idx0[q]] = f0[q]
                risk[idx0[q]] = r0[q] if f0[q] else np.nan
            _sk.apply_probes(f0, r0, idx0, pseg, pstart, off, u0, tau, esc, ris, co, alive, cap)
    # stage 1: collision of every live point up to the caps
    for e in range(n_e):
        if alive[e]:
            for k in range(cap[e]):
                p = off[e] + k
                free[p] = _free(pts, caps, p, sel[e], bounded, lower, upper, col0, col1, one)
    lim = _sk.collision_limits(free, off, alive, cap, co, counts)
    # stage 2: coarse risk
    coarse, coff, idx2 = _sk.coarse_points(lim, off, stride, risk)
    _risk_of(caps, idx2, rk, risk, idx2, par)
    n_risk += idx2.shape[0]
    # stage 3: fine risk before the first coarse violation
    idx3 = _sk.fine_points(risk, off, lim, coarse, coff, u0, tau, esc, ris, co, strict, fine)
    _risk_of(caps, idx3, rk, risk, idx3, par)
    n_risk += idx3.shape[0]
    prefix = _sk.prefixes(free, risk, off, lim, u0, tau, esc, ris, strict, fine)
    return free, risk, prefix, n_risk


def threads_allowed() -> bool:
    """Risk batches may use numba's threads now: more than one, and not a forked child."""
    import numba

    if numba.get_num_threads() > 1 and not _risk._state["forked"]:
        _risk._state["threads_used"] = True  # a later fork must not use them (see risk._numba)
        return True
    return False
