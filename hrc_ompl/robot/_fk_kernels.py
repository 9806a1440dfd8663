"""Numba kernels of the batched forward kinematics (fused FK + capsule placement).

They run the kinematic tree described by :class:`hrc_ompl.robot.chain.KinematicChain`
arrays; nothing about the UR16e is written here. Link slots are visited in
``order`` (parents first). ``jtype``: 0 fixed, 1 revolute about the joint
frame's z axis (fast path), 2 revolute about a general unit axis, 3 prismatic.

Layout: the batch is cut into chunks of ``CHUNK`` configurations; inside a
chunk each link pose is kept structure-of-arrays, ``M[k, r, b]`` with
``r`` = the 12 entries of the 3x4 block (row-major), so the inner loop over
``b`` is contiguous and the working set stays in cache. This is about twice
as fast as one 3x4 block per configuration (measured, ``hrc-ompl bench kernels``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

FIXED, REVOLUTE_Z, REVOLUTE, PRISMATIC = 0, 1, 2, 3
CHUNK = 256


@njit(cache=True)
def _chunk_poses(q, b0, nb, order, parent, origin, axis, jtype, qidx, M):
    """Fill ``M[k, :, :nb]`` (3x4 poses, SoA) for configurations ``q[b0:b0+nb]``."""
    for kk in range(order.shape[0]):
        k = order[kk]
        p = parent[k]
        o = origin[k]
        t = jtype[k]
        qi = qidx[k]
        o00, o01, o02, o03 = o[0, 0], o[0, 1], o[0, 2], o[0, 3]
        o10, o11, o12, o13 = o[1, 0], o[1, 1], o[1, 2], o[1, 3]
        o20, o21, o22, o23 = o[2, 0], o[2, 1], o[2, 2], o[2, 3]
        ux, uy, uz = axis[k, 0], axis[k, 1], axis[k, 2]
        mk = M[k]
        for b in range(nb):
            # P = M[p] @ origin[k]
            if p < 0:
                P00, P01, P02, P03 = o00, o01, o02, o03
                P10, P11, P12, P13 = o10, o11, o12, o13
                P20, P21, P22, P23 = o20, o21, o22, o23
            else:
                m = M[p]
                a0, a1, a2, a3 = m[0, b], m[1, b], m[2, b], m[3, b]
                P00 = a0 * o00 + a1 * o10 + a2 * o20
                P01 = a0 * o01 + a1 * o11 + a2 * o21
                P02 = a0 * o02 + a1 * o12 + a2 * o22
                P03 = a0 * o03 + a1 * o13 + a2 * o23 + a3
                a0, a1, a2, a3 = m[4, b], m[5, b], m[6, b], m[7, b]
                P10 = a0 * o00 + a1 * o10 + a2 * o20
                P11 = a0 * o01 + a1 * o11 + a2 * o21
                P12 = a0 * o02 + a1 * o12 + a2 * o22
                P13 = a0 * o03 + a1 * o13 + a2 * o23 + a3
                a0, a1, a2, a3 = m[8, b], m[9, b], m[10, b], m[11, b]
                P20 = a0 * o00 + a1 * o10 + a2 * o20
                P21 = a0 * o01 + a1 * o11 + a2 * o21
                P22 = a0 * o02 + a1 * o12 + a2 * o22
                P23 = a0 * o03 + a1 * o13 + a2 * o23 + a3
            if t == REVOLUTE_Z:
                # P @ Rz(th)
                th = q[b0 + b, qi]
                c = np.cos(th)
                s = np.sin(th)
                mk[0, b] = c * P00 + s * P01
                mk[1, b] = c * P01 - s * P00
                mk[2, b] = P02
                mk[3, b] = P03
                mk[4, b] = c * P10 + s * P11
                mk[5, b] = c * P11 - s * P10
                mk[6, b] = P12
                mk[7, b] = P13
                mk[8, b] = c * P20 + s * P21
                mk[9, b] = c * P21 - s * P20
                mk[10, b] = P22
                mk[11, b] = P23
            elif t == REVOLUTE:
                # P @ R(axis, th), Rodrigues
                th = q[b0 + b, qi]
                c = np.cos(th)
                s = np.sin(th)
                v = 1.0 - c
                r00 = c + ux * ux * v
                r01 = ux * uy * v - uz * s
                r02 = ux * uz * v + uy * s
                r10 = uy * ux * v + uz * s
                r11 = c + uy * uy * v
                r12 = uy * uz * v - ux * s
                r20 = uz * ux * v - uy * s
                r21 = uz * uy * v + ux * s
                r22 = c + uz * uz * v
                mk[0, b] = P00 * r00 + P01 * r10 + P02 * r20
                mk[1, b] = P00 * r01 + P01 * r11 + P02 * r21
                mk[2, b] = P00 * r02 + P01 * r12 + P02 * r22
                mk[3, b] = P03
                mk[4, b] = P10 * r00 + P11 * r10 + P12 * r20
                mk[5, b] = P10 * r01 + P11 * r11 + P12 * r21
                mk[6, b] = P10 * r02 + P11 * r12 + P12 * r22
                mk[7, b] = P13
                mk[8, b] = P20 * r00 + P21 * r10 + P22 * r20
                mk[9, b] = P20 * r01 + P21 * r11 + P22 * r21
                mk[10, b] = P20 * r02 + P21 * r12 + P22 * r22
                mk[11, b] = P23
            else:
                d = 0.0
                if t == PRISMATIC:
                    d = q[b0 + b, qi]
                mk[0, b] = P00
                mk[1, b] = P01
                mk[2, b] = P02
                mk[3, b] = P03 + d * (P00 * ux + P01 * uy + P02 * uz)
                mk[4, b] = P10
                mk[5, b] = P11
                mk[6, b] = P12
                mk[7, b] = P13 + d * (P10 * ux + P11 * uy + P12 * uz)
                mk[8, b] = P20
                mk[9, b] = P21
                mk[10, b] = P22
                mk[11, b] = P23 + d * (P20 * ux + P21 * uy + P22 * uz)


@njit(cache=True, inline="always")
def _store(m, b, o):
    """Write SoA pose ``m[:, b]`` as a 4x4 homogeneous matrix into ``o``."""
    o[0, 0] = m[0, b]
    o[0, 1] = m[1, b]
    o[0, 2] = m[2, b]
    o[0, 3] = m[3, b]
    o[1, 0] = m[4, b]
    o[1, 1] = m[5, b]
    o[1, 2] = m[6, b]
    o[1, 3] = m[7, b]
    o[2, 0] = m[8, b]
    o[2, 1] = m[9, b]
    o[2, 2] = m[10, b]
    o[2, 3] = m[11, b]
    o[3, 0] = 0.0
    o[3, 1] = 0.0
    o[3, 2] = 0.0
    o[3, 3] = 1.0


@njit(cache=True)
def link_poses_kernel(q, order, parent, origin, axis, jtype, qidx, out):
    """``out[b, k]`` = 4x4 world pose of link slot ``k`` for ``q[b]``; ``out`` is (B, K, 4, 4)."""
    B = q.shape[0]
    K = origin.shape[0]
    M = np.zeros((K, 12, CHUNK))
    for b0 in range(0, B, CHUNK):
        nb = min(CHUNK, B - b0)
        _chunk_poses(q, b0, nb, order, parent, origin, axis, jtype, qidx, M)
        for b in range(nb):
            for k in range(K):
                _store(M[k], b, out[b0 + b, k])


@njit(cache=True)
def capsules_kernel(q, order, parent, origin, axis, jtype, qidx, cap_link, cap_local, out):
    """World capsule segments: ``out[b, c, e]`` = pose(cap_link[c]) @ cap_local[c, e].

    ``cap_local`` is (L, 2, 3) (segment end points in the link frame); ``out`` is
    (B, L, 2, 3). Only the link slots in ``order`` are evaluated.
    """
    B = q.shape[0]
    K = origin.shape[0]
    L = cap_link.shape[0]
    M = np.zeros((K, 12, CHUNK))
    for b0 in range(0, B, CHUNK):
        nb = min(CHUNK, B - b0)
        _chunk_poses(q, b0, nb, order, parent, origin, axis, jtype, qidx, M)
        for c in range(L):
            m = M[cap_link[c]]
            for e in range(2):
                x = cap_local[c, e, 0]
                y = cap_local[c, e, 1]
                z = cap_local[c, e, 2]
                for b in range(nb):
                    o = out[b0 + b, c, e]
                    o[0] = m[0, b] * x + m[1, b] * y + m[2, b] * z + m[3, b]
                    o[1] = m[4, b] * x + m[5, b] * y + m[6, b] * z + m[7, b]
                    o[2] = m[8, b] * x + m[9, b] * y + m[10, b] * z + m[11, b]


@njit(cache=True)
def single_pose_kernel(q, order, parent, origin, axis, jtype, qidx, target, out):
    """``out[b]`` = 4x4 world pose of link slot ``target`` (``order`` ends at it)."""
    B = q.shape[0]
    K = origin.shape[0]
    M = np.zeros((K, 12, CHUNK))
    for b0 in range(0, B, CHUNK):
        nb = min(CHUNK, B - b0)
        _chunk_poses(q, b0, nb, order, parent, origin, axis, jtype, qidx, M)
        m = M[target]
        for b in range(nb):
            _store(m, b, out[b0 + b])
