"""Numba kernels of the per-frame perception hot path (compiled once, cached).

- :func:`readout_kernel`: nearest-cluster median depth in a window per landmark.
- :func:`refine_kernel`: surface -> joint-centre Newton solve per joint ray,
  with the partial slope (observability) from a finite difference, capsules
  placed like :meth:`hrc_ompl.human.HumanModel.capsules` (no inflation).
- :func:`derive_trunk_kernel`: CLAV, C7, L3 from shoulders and hips
  (the numba twin of :func:`hrc_ompl.perception.landmarks._derive_trunk`).

The numpy-facing wrappers and their documentation live in
:mod:`hrc_ompl.perception.depth` and :mod:`hrc_ompl.perception.lifting`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hrc_ompl.human import BONES, JOINT_INDEX
from hrc_ompl.perception.render import _capsule_t

_BA = BONES[:, 0].copy()
_BB = BONES[:, 1].copy()
#: (15, 4) bone neighbours of each joint, padded with -1.
_NBR = np.full((15, 4), -1, dtype=np.int64)
for _a, _b in BONES:
    _NBR[_a, np.argmax(_NBR[_a] < 0)] = _b
    _NBR[_b, np.argmax(_NBR[_b] < 0)] = _a
CLAV, C7, L3 = JOINT_INDEX["CLAV"], JOINT_INDEX["C7"], JOINT_INDEX["L3"]
LSHO, RSHO = JOINT_INDEX["LSHO"], JOINT_INDEX["RSHO"]
LHIP, RHIP = JOINT_INDEX["LHIP"], JOINT_INDEX["RHIP"]
FOREARM_L, FOREARM_R = 6, 7  # bone indices LAEL-LWPS, RAEL-RWPS


# ---------------------------------------------------------------------------
# Depth read-out
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def _window(depth, f, u, v, r, dmin, dmax, buf):
    h, w = depth.shape[1], depth.shape[2]
    n = 0
    for y in range(max(0, v - r), min(h, v + r + 1)):
        for x in range(max(0, u - r), min(w, u + r + 1)):
            d = depth[f, y, x]
            if d > dmin and d < dmax:  # False for NaN
                # insertion sort
                i = n
                while i > 0 and buf[i - 1] > d:
                    buf[i] = buf[i - 1]
                    i -= 1
                buf[i] = d
                n += 1
    return n


@numba.njit(cache=True)
def _cluster_pick(buf, n, centre, gap_abs, gap_rel, frac, min_px, rng):
    """Median of the cluster holding the centre pixel's depth if well supported,
    else of the nearest well-supported cluster; NaN when there is none.
    ``rng[0], rng[1]`` receive the chosen cluster's depth range."""
    support = max(min_px, int(math.ceil(frac * n)))
    near = np.nan
    i = 0
    while i < n:
        j = i
        while j + 1 < n and buf[j + 1] - buf[j] <= max(gap_abs, gap_rel * buf[j]):
            j += 1
        if j - i + 1 >= support:
            lo = i + (j - i) // 2
            hi = i + (j - i + 1) // 2
            med = 0.5 * (buf[lo] + buf[hi])
            if buf[i] <= centre <= buf[j]:
                rng[0], rng[1] = buf[i], buf[j]
                return med
            if not math.isfinite(near):
                near = med
                rng[0], rng[1] = buf[i], buf[j]
        i = j + 1
    return near


@numba.njit(cache=True)
def _inner_median(depth, f, u, v, lo, hi, buf):
    """Median of the 3x3 pixels around (u, v) within [lo, hi], and their count."""
    h, w = depth.shape[1], depth.shape[2]
    n = 0
    for y in range(max(0, v - 1), min(h, v + 2)):
        for x in range(max(0, u - 1), min(w, u + 2)):
            d = depth[f, y, x]
            if d >= lo and d <= hi:
                i = n
                while i > 0 and buf[i - 1] > d:
                    buf[i] = buf[i - 1]
                    i -= 1
                buf[i] = d
                n += 1
    if n == 0:
        return np.nan, 0
    return 0.5 * (buf[(n - 1) // 2] + buf[n // 2]), n


@numba.njit(cache=True)
def readout_kernel(
    depth, fi, ui, vi, r1, r2, min_valid, dmin, dmax, gap_abs, gap_rel, frac, min_px, out
):
    """out[k] = robust depth at (fi[k], vi[k], ui[k]); NaN when untrustworthy."""
    buf = np.empty((2 * r2 + 1) ** 2)
    inner = np.empty(9)
    rng = np.empty(2)
    h, w = depth.shape[1], depth.shape[2]
    for k in range(fi.shape[0]):
        c = np.nan
        if 0 <= vi[k] < h and 0 <= ui[k] < w:
            c = depth[fi[k], vi[k], ui[k]]  # NaN or out of range: no centre preference
        n = _window(depth, fi[k], ui[k], vi[k], r1, dmin, dmax, buf)
        if n < min_valid and r2 > r1:
            n = _window(depth, fi[k], ui[k], vi[k], r2, dmin, dmax, buf)
        if n < min_valid:
            out[k] = np.nan
            continue
        med = _cluster_pick(buf, n, c, gap_abs, gap_rel, frac, min_px, rng)
        if math.isfinite(med) and r1 > 1:
            # The chosen surface's centre 3x3: less curvature bias on thin limbs.
            m3, n3 = _inner_median(depth, fi[k], ui[k], vi[k], rng[0], rng[1], inner)
            if n3 >= 5:
                med = m3
        out[k] = med


# ---------------------------------------------------------------------------
# Trunk derivation (MediaPipe layout)
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def _norm3(x, y, z):
    return math.sqrt(x * x + y * y + z * z)


@numba.njit(cache=True)
def derive_trunk_kernel(p, ok, up_ref, c_up, c_back, l3_frac):
    """In place on one skeleton ``p (15, 3)``, ``ok (15,)``; ``up_ref`` is world +Z in p's frame."""
    ok[CLAV] = False
    ok[C7] = False
    ok[L3] = False
    for q in range(3):
        p[CLAV, q] = np.nan
        p[C7, q] = np.nan
        p[L3, q] = np.nan
    if not (ok[LSHO] and ok[RSHO]):
        return
    lx, ly, lz = p[LSHO, 0] - p[RSHO, 0], p[LSHO, 1] - p[RSHO, 1], p[LSHO, 2] - p[RSHO, 2]
    wdt = _norm3(lx, ly, lz)
    if not wdt > 1e-9:
        return
    lx, ly, lz = lx / wdt, ly / wdt, lz / wdt
    cx = 0.5 * (p[LSHO, 0] + p[RSHO, 0])
    cy = 0.5 * (p[LSHO, 1] + p[RSHO, 1])
    cz = 0.5 * (p[LSHO, 2] + p[RSHO, 2])
    hips = ok[LHIP] and ok[RHIP]
    px = 0.5 * (p[LHIP, 0] + p[RHIP, 0])
    py = 0.5 * (p[LHIP, 1] + p[RHIP, 1])
    pz = 0.5 * (p[LHIP, 2] + p[RHIP, 2])
    ux, uy, uz = up_ref[0], up_ref[1], up_ref[2]
    if hips:
        tx, ty, tz = cx - px, cy - py, cz - pz
        tn = _norm3(tx, ty, tz)
        if tn > 1e-9:
            ux, uy, uz = tx / tn, ty / tn, tz / tn
    dot = ux * lx + uy * ly + uz * lz
    ux, uy, uz = ux - dot * lx, uy - dot * ly, uz - dot * lz
    un = _norm3(ux, uy, uz)
    if not un > 1e-9:
        ux, uy, uz = up_ref[0], up_ref[1], up_ref[2]
        dot = ux * lx + uy * ly + uz * lz
        ux, uy, uz = ux - dot * lx, uy - dot * ly, uz - dot * lz
        un = _norm3(ux, uy, uz)
        if not un > 1e-9:
            return
    ux, uy, uz = ux / un, uy / un, uz / un
    # forward = lateral x up
    fx = ly * uz - lz * uy
    fy = lz * ux - lx * uz
    fz = lx * uy - ly * ux
    c7x = cx + wdt * (c_up * ux - c_back * fx)
    c7y = cy + wdt * (c_up * uy - c_back * fy)
    c7z = cz + wdt * (c_up * uz - c_back * fz)
    p[CLAV, 0], p[CLAV, 1], p[CLAV, 2] = cx, cy, cz
    p[C7, 0], p[C7, 1], p[C7, 2] = c7x, c7y, c7z
    ok[CLAV] = True
    ok[C7] = True
    if hips:
        p[L3, 0] = px + l3_frac * (c7x - px)
        p[L3, 1] = py + l3_frac * (c7y - py)
        p[L3, 2] = pz + l3_frac * (c7z - pz)
        ok[L3] = True


# ---------------------------------------------------------------------------
# Capsules and the refinement
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def _build_capsules(p, hand, head0, head1, seg):
    """HumanModel geometry (no inflation) on p (15, 3) -> seg (15, 2, 3); NaN propagates."""
    for k in range(14):
        for q in range(3):
            seg[k, 0, q] = p[_BA[k], q]
            seg[k, 1, q] = p[_BB[k], q]
    if hand > 0:
        for k in (FOREARM_L, FOREARM_R):
            vx = seg[k, 1, 0] - seg[k, 0, 0]
            vy = seg[k, 1, 1] - seg[k, 0, 1]
            vz = seg[k, 1, 2] - seg[k, 0, 2]
            n = _norm3(vx, vy, vz)
            if n > 1e-9:
                seg[k, 1, 0] += hand * vx / n
                seg[k, 1, 1] += hand * vy / n
                seg[k, 1, 2] += hand * vz / n
    vx, vy, vz = p[C7, 0] - p[L3, 0], p[C7, 1] - p[L3, 1], p[C7, 2] - p[L3, 2]
    n = _norm3(vx, vy, vz)
    if n > 1e-9:
        dx, dy, dz = vx / n, vy / n, vz / n
    elif math.isfinite(n):
        dx, dy, dz = 0.0, 0.0, 1.0
    else:
        dx, dy, dz = np.nan, np.nan, np.nan
    seg[14, 0, 0] = p[C7, 0] + head0 * dx
    seg[14, 0, 1] = p[C7, 1] + head0 * dy
    seg[14, 0, 2] = p[C7, 2] + head0 * dz
    seg[14, 1, 0] = p[C7, 0] + head1 * dx
    seg[14, 1, 1] = p[C7, 1] + head1 * dy
    seg[14, 1, 2] = p[C7, 2] + head1 * dz


@numba.njit(cache=True)
def _raycast(rx, ry, rz, seg, rad):
    """Planar depth of the first hit of pixel ray (rx, ry, rz) (ry = 1) on seg; inf on a miss."""
    return _raycast_hit(rx, ry, rz, seg, rad)[0]


@numba.njit(cache=True)
def _raycast_hit(rx, ry, rz, seg, rad):
    """(planar depth, capsule index) of the first hit; (inf, -1) on a miss."""
    nrm = math.sqrt(rx * rx + ry * ry + rz * rz)
    ux, uy, uz = rx / nrm, ry / nrm, rz / nrm
    best = np.inf
    hit = -1
    for k in range(seg.shape[0]):
        ok = rad[k] > 0.0
        for e in range(2):
            for q in range(3):
                ok = ok and math.isfinite(seg[k, e, q])
        if not ok:
            continue
        t = _capsule_t(
            ux, uy, uz, seg[k, 0, 0], seg[k, 0, 1], seg[k, 0, 2],
            seg[k, 1, 0], seg[k, 1, 1], seg[k, 1, 2], rad[k],
        )  # fmt: skip
        if t > 0.0:
            d = t * uy
            if d < best:
                best = d
                hit = k
    return best, hit


@numba.njit(cache=True)
def refine_kernel(
    pc, acc, jdir, rays, d_meas, off0, rad, hand, head0, head1,
    derive, up_ref, c_up, c_back, l3_frac, n_iter, step, min_obs, max_off,
    own, r_own, direct_margin, rigid_slope, max_resid, jvalid, col, ref_bone, fore,
    d_out, flag_out,
):  # fmt: skip
    """Solve S_j(D_j) = d_meas_j per joint ray (see lifting.lift_landmarks).

    pc (F, 15, 3) camera-frame joints (NaN where missing), acc (F, 15) accepted,
    jdir (nd,) joint of each ray, rays (F, nd, 3) with Y = 1, d_meas/off0 (F, nd).
    Writes the final planar depth and a verdict per joint ray (flag_out):
    0 trusted; 1 unobservable (the seen surface is not the joint's own end cap
    and does not move rigidly with it, or the solve did not converge, or a
    missing neighbour's bone is end-on to the camera); 2 not judged (a
    missing bone neighbour leaves the body model incomplete; the initial
    offset is kept).
    """
    nf, nd = rays.shape[0], rays.shape[1]
    seg = np.empty((15, 2, 3))
    seg2 = np.empty((15, 2, 3))
    p = np.empty((15, 3))
    p2 = np.empty((15, 3))
    ok = np.empty(15, dtype=np.bool_)
    ok2 = np.empty(15, dtype=np.bool_)
    surf = np.empty(nd)
    hit = np.empty(nd, dtype=np.int64)
    slope = np.empty(nd)
    dd = np.empty(nd)
    complete = np.empty(nd, dtype=np.bool_)
    for f in range(nf):
        for j in range(15):
            ok[j] = acc[f, j]
            for q in range(3):
                p[j, q] = pc[f, j, q] if acc[f, j] else np.nan
        for a in range(nd):
            dd[a] = d_meas[f, a] + off0[f, a]
            slope[a] = np.nan
        if derive:
            derive_trunk_kernel(p, ok, up_ref, c_up, c_back, l3_frac)
        for a in range(nd):
            j = jdir[a]
            complete[a] = True
            for k in range(4):
                nb = _NBR[j, k]
                if nb >= 0 and not ok[nb]:
                    complete[a] = False
        for it in range(n_iter + 1):
            for a in range(nd):
                j = jdir[a]
                if ok[j] and math.isfinite(dd[a]):
                    for q in range(3):
                        p[j, q] = dd[a] * rays[f, a, q]
            if derive:
                derive_trunk_kernel(p, ok, up_ref, c_up, c_back, l3_frac)
            _build_capsules(p, hand, head0, head1, seg)
            for a in range(nd):
                j = jdir[a]
                if not (ok[j] and math.isfinite(dd[a])):
                    surf[a] = np.nan
                    hit[a] = -1
                    continue
                surf[a], hit[a] = _raycast_hit(
                    rays[f, a, 0], rays[f, a, 1], rays[f, a, 2], seg, rad
                )
            if it == n_iter:
                break
            for a in range(nd):
                j = jdir[a]
                if not complete[a]:
                    slope[a] = np.inf
                    continue
                if not math.isfinite(surf[a]):
                    slope[a] = np.nan
                    continue
                for jj in range(15):
                    ok2[jj] = ok[jj]
                    for q in range(3):
                        p2[jj, q] = p[jj, q]
                for q in range(3):
                    p2[j, q] += step * rays[f, a, q]
                if derive and (j in (LSHO, RSHO, LHIP, RHIP)):
                    derive_trunk_kernel(p2, ok2, up_ref, c_up, c_back, l3_frac)
                _build_capsules(p2, hand, head0, head1, seg2)
                s2 = _raycast(rays[f, a, 0], rays[f, a, 1], rays[f, a, 2], seg2, rad)
                slope[a] = (s2 - surf[a]) / step
            for a in range(nd):
                sl = slope[a]
                if not (complete[a] and math.isfinite(sl) and sl >= min_obs):
                    continue
                new = dd[a] + (d_meas[f, a] - surf[a]) / min(max(sl, 0.25), 1.5)
                off = new - d_meas[f, a]
                if off >= 0.0 and off <= max_off:
                    dd[a] = new
        for a in range(nd):
            d_out[f, a] = dd[a]
            j = jdir[a]
            flag_out[f, a] = 0
            if not (acc[f, j] and math.isfinite(d_meas[f, a])):
                continue
            rl = math.sqrt(rays[f, a, 0] ** 2 + rays[f, a, 1] ** 2 + rays[f, a, 2] ** 2)
            if complete[a]:
                k = hit[a]
                direct = (
                    k >= 0 and own[j, k] and (dd[a] - d_meas[f, a]) * rl <= r_own[j] + direct_margin
                )
                sl = slope[a]
                good = (
                    math.isfinite(sl)
                    and sl >= min_obs
                    and abs(d_meas[f, a] - surf[a]) <= max_resid
                    and (direct or sl >= rigid_slope)
                )
                flag_out[f, a] = 0 if good else 1
            else:
                flag_out[f, a] = 2
                for q in range(4):
                    nb = _NBR[j, q]
                    if nb < 0 or jvalid[f, nb] or col[nb] < 0:
                        continue
                    b = col[nb]
                    lat = (
                        math.sqrt(
                            (rays[f, a, 0] - rays[f, b, 0]) ** 2
                            + (rays[f, a, 2] - rays[f, b, 2]) ** 2
                        )
                        * d_meas[f, a]
                    )
                    if lat < fore * ref_bone[j, nb]:  # False for NaN pixels
                        flag_out[f, a] = 1


# ---------------------------------------------------------------------------
# Constant-velocity Kalman update (per joint, axes share one 2x2 covariance)
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def kalman_kernel(
    dt, z, m, x, v, ppp, ppv, pvv, alive, since, rejects,
    r, q, v0, gate_m, gate_sigma, reinit_after, max_coast, reset_after, out, report, spread,
):  # fmt: skip
    """One predict/gate/update step for 15 joints, in place (see KalmanJointFilter)."""
    for j in range(z.shape[0]):
        if alive[j] and dt > 0.0:
            for q3 in range(3):
                x[j, q3] += v[j, q3] * dt
            a, b, c = ppp[j], ppv[j], pvv[j]
            ppp[j] = a + 2 * dt * b + dt * dt * c + q * dt**4 / 4
            ppv[j] = b + dt * c + q * dt**3 / 2
            pvv[j] = c + q * dt * dt
            since[j] += dt
        measured = False
        if m[j]:
            if alive[j]:
                s = ppp[j] + r
                d2 = 0.0
                for q3 in range(3):
                    d2 += (z[j, q3] - x[j, q3]) ** 2
                if math.sqrt(d2) > gate_m + gate_sigma * math.sqrt(s):
                    rejects[j] += 1
                    if rejects[j] >= reinit_after:
                        alive[j] = False  # restart below at the measurement
                else:
                    rejects[j] = 0
                    kp, kv = ppp[j] / s, ppv[j] / s
                    for q3 in range(3):
                        y = z[j, q3] - x[j, q3]
                        x[j, q3] += kp * y
                        v[j, q3] += kv * y
                    a, b, c = ppp[j], ppv[j], pvv[j]
                    pvv[j] = c - kv * b
                    ppv[j] = (1 - kp) * b
                    ppp[j] = (1 - kp) * a
                    since[j] = 0.0
                    measured = True
            if not alive[j]:
                for q3 in range(3):
                    x[j, q3] = z[j, q3]
                    v[j, q3] = 0.0
                ppp[j], ppv[j], pvv[j] = r, 0.0, v0 * v0
                alive[j] = True
                since[j] = 0.0
                rejects[j] = 0
                measured = True
        if alive[j] and since[j] > reset_after:
            alive[j] = False
        rep = measured or (alive[j] and max_coast > 0.0 and since[j] <= max_coast + 1e-9)
        report[j] = rep
        for q3 in range(3):
            out[j, q3] = x[j, q3] if rep else np.nan
        spread[j] = math.sqrt(ppp[j]) if rep else np.nan


# ---------------------------------------------------------------------------
# Skeleton plausibility (see lifting._plausible, the reference implementation)
# ---------------------------------------------------------------------------
@numba.njit(cache=True)
def _uf_find(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@numba.njit(cache=True)
def _ray_bridge_nb(pa, pc, origin, ray, lo1, hi1, lo2, hi2, depths):
    for i in range(depths.shape[0]):
        d = depths[i]
        qx = origin[0] + d * ray[0]
        qy = origin[1] + d * ray[1]
        qz = origin[2] + d * ray[2]
        ra = _norm3(qx - pa[0], qy - pa[1], qz - pa[2])
        if ra < lo1 or ra > hi1:
            continue
        rc = _norm3(qx - pc[0], qy - pc[1], qz - pc[2])
        if lo2 <= rc <= hi2:
            return True
    return False


@numba.njit(cache=True)
def _labels(alive, e, ok_e, parent, comp):
    n = alive.shape[0]
    for j in range(n):
        parent[j] = j
    for k in range(e.shape[0]):
        a, b = e[k, 0], e[k, 1]
        if ok_e[k] and alive[a] and alive[b]:
            ra, rb = _uf_find(parent, a), _uf_find(parent, b)
            if ra != rb:
                parent[ra] = rb
    for j in range(n):
        comp[j] = _uf_find(parent, j) if alive[j] else -1


@numba.njit(cache=True)
def _comp_evidence(comp, c, e, ok_e, nominal):
    ev = 0.0
    for k in range(e.shape[0]):
        if ok_e[k] and comp[e[k, 0]] == c and comp[e[k, 1]] == c:
            ev += nominal[k]
    return ev


@numba.njit(cache=True)
def plausible_kernel(
    points, valid, rays, origin, no_reading, e, lo, hi, nominal, skip, skip_hi, sb,
    spine, trunk, nodes, min_ev, min_joints, depths, out,
):  # fmt: skip
    """Per frame, the joints of the best-supported self-consistent body part (in place on out)."""
    nf, n = points.shape[0], points.shape[1]
    ne = e.shape[0]
    ok_e = np.empty(ne, dtype=np.bool_)
    alive = np.empty(n, dtype=np.bool_)
    inb = np.empty(n, dtype=np.bool_)
    parent = np.empty(n, dtype=np.int64)
    comp = np.empty(n, dtype=np.int64)
    count = np.empty(n, dtype=np.int64)
    deg = np.empty(n, dtype=np.int64)
    for f in range(nf):
        for j in range(n):
            out[f, j] = False
            alive[j] = valid[f, j] and nodes[j]
        all_ok = True
        for k in range(ne):
            a, b = e[k, 0], e[k, 1]
            ok = valid[f, a] and valid[f, b]
            if ok:
                d = _norm3(
                    points[f, a, 0] - points[f, b, 0],
                    points[f, a, 1] - points[f, b, 1],
                    points[f, a, 2] - points[f, b, 2],
                )
                ok = lo[k] <= d <= hi[k]
            ok_e[k] = ok
            all_ok = all_ok and ok
        n_alive = 0
        full = True
        for j in range(n):
            if alive[j]:
                n_alive += 1
            if nodes[j] and not valid[f, j]:
                full = False
        if n_alive == 0:
            continue
        if all_ok and full:
            for j in range(n):
                out[f, j] = valid[f, j]
            continue
        best_c = -1
        best_ev = 0.0
        for _ in range(n):
            _labels(alive, e, ok_e, parent, comp)
            best_c = -1
            key_ev, key_tr, key_mn = -1.0, -1, 0
            for c in range(n):
                if not alive[c] or comp[c] != c:
                    continue
                ev = _comp_evidence(comp, c, e, ok_e, nominal)
                tr = 0
                mn = n
                for j in range(n):
                    if comp[j] == c:
                        if trunk[j]:
                            tr += 1
                        mn = min(mn, j)
                evr = round(ev * 1e9) / 1e9
                if (evr > key_ev) or (
                    evr == key_ev and (tr > key_tr or (tr == key_tr and -mn > key_mn))
                ):
                    key_ev, key_tr, key_mn = evr, tr, -mn
                    best_c, best_ev = c, ev
            for j in range(n):
                inb[j] = comp[j] == best_c and best_c >= 0
                count[j] = 0
                deg[j] = 0
            n_bad = 0
            for k in range(ne):
                a, b = e[k, 0], e[k, 1]
                if inb[a] and inb[b]:
                    deg[a] += 1
                    deg[b] += 1
                    if not ok_e[k]:
                        count[a] += 1
                        count[b] += 1
                        n_bad += 1
            if n_bad == 0:
                break
            top = 0
            for j in range(n):
                top = max(top, count[j])
            rmax = -1.0
            for j in range(n):
                if count[j] == top:
                    rmax = max(rmax, count[j] / max(deg[j], 1))
            for j in range(n):
                if count[j] == top and count[j] / max(deg[j], 1) >= rmax - 1e-12:
                    alive[j] = False
        if best_c < 0:
            continue
        grown = True
        while grown:
            grown = False
            for row in range(skip.shape[0]):
                for orient in range(2):
                    if orient == 0:
                        x, m_, y = skip[row, 0], skip[row, 1], skip[row, 2]
                        l1, h1, l2, h2 = sb[row, 0], sb[row, 1], sb[row, 2], sb[row, 3]
                    else:
                        x, m_, y = skip[row, 2], skip[row, 1], skip[row, 0]
                        l1, h1, l2, h2 = sb[row, 2], sb[row, 3], sb[row, 0], sb[row, 1]
                    if not inb[x] or inb[y] or not alive[y] or inb[m_]:
                        continue
                    has_ray = (
                        math.isfinite(rays[f, m_, 0])
                        and math.isfinite(rays[f, m_, 1])
                        and math.isfinite(rays[f, m_, 2])
                    )
                    ok = False
                    if no_reading[f, m_]:
                        if has_ray:
                            ok = _ray_bridge_nb(
                                points[f, x], points[f, y], origin, rays[f, m_], l1, h1, l2, h2,
                                depths,
                            )  # fmt: skip
                        else:
                            d = _norm3(
                                points[f, x, 0] - points[f, y, 0],
                                points[f, x, 1] - points[f, y, 1],
                                points[f, x, 2] - points[f, y, 2],
                            )
                            ok = d <= skip_hi[row]
                    elif spine[m_] and has_ray:
                        ok = _ray_bridge_nb(
                            points[f, x], points[f, y], origin, rays[f, m_], l1, h1, l2, h2, depths
                        ) and (_comp_evidence(comp, comp[y], e, ok_e, nominal) >= min_ev)
                    if ok:
                        cy = comp[y]
                        for j in range(n):
                            if comp[j] == cy:
                                inb[j] = True
                        grown = True
        n_best = 0
        for j in range(n):
            if inb[j]:
                n_best += 1
        if best_ev >= min_ev and n_best >= min_joints:
            for j in range(n):
                out[f, j] = inb[j]


@numba.njit(cache=True)
def derive_trunk_batch(p, ok, up_ref, c_up, c_back, l3_frac):
    """:func:`derive_trunk_kernel` over frames: ``p (F, 15, 3)``, ``ok (F, 15)`` in place."""
    for f in range(p.shape[0]):
        derive_trunk_kernel(p[f], ok[f], up_ref, c_up, c_back, l3_frac)
