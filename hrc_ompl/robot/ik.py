"""Closed-form inverse kinematics of the Universal Robots geometry (up to 8 solutions).

The UR arms have three parallel middle axes (shoulder lift, elbow, wrist 1),
which gives the classic closed form: θ1 from the wrist-centre position, θ5
from the flange position, θ6 from the orientation, then a planar 2-link
problem for θ2, θ3 and θ4 from the remaining sum. Derivation: K. P. Hawkins,
"Analytic Inverse Kinematics for the Universal Robots UR-5/UR-10 Arms",
Georgia Tech, 2013 (standard DH, α = (π/2, 0, 0, π/2, −π/2, 0)).

The DH constants are read from the robot's URDF (joint origins) and checked
against the URDF forward kinematics when the solver is built; every returned
solution is verified by FK.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import ModelFileError
from hrc_ompl.robot.limits import wrap_angle

__all__ = ["URAnalyticIK", "dh_transform"]

#: UR standard-DH twist angles α_1..α_6 (rad).
UR_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
_GEOM_TOL = 1e-9


def dh_transform(theta: float, d: float, a: float, alpha: float) -> NDArray[np.float64]:
    """Standard DH link transform ``Rz(θ) Tz(d) Tx(a) Rx(α)``, ``(4, 4)``."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _dh_batch(theta, d, a, alpha: float) -> NDArray[np.float64]:
    """Batched :func:`dh_transform`: theta, d, a (m,) -> (m, 4, 4)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros((len(theta), 4, 4))
    T[:, 0, 0], T[:, 0, 1], T[:, 0, 2], T[:, 0, 3] = ct, -st * ca, st * sa, a * ct
    T[:, 1, 0], T[:, 1, 1], T[:, 1, 2], T[:, 1, 3] = st, ct * ca, -ct * sa, a * st
    T[:, 2, 1], T[:, 2, 2], T[:, 2, 3] = sa, ca, d
    T[:, 3, 3] = 1.0
    return T


def _inv_h(T: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of homogeneous transforms (..., 4, 4)."""
    out = np.zeros_like(T)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -(Rt @ T[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


@dataclass(frozen=True)
class URAnalyticIK:
    """Analytic IK for a UR-type arm with standard-DH constants (m).

    ``fk`` is the robot's flange FK ``q (B, 6) -> (B, 4, 4)`` used to verify
    the solutions.
    """

    d1: float
    a2: float
    a3: float
    d4: float
    d5: float
    d6: float
    fk: object

    @classmethod
    def from_robot(cls, robot) -> URAnalyticIK:
        """Read the DH constants from the URDF joint origins and check them by FK.

        The URDF must place joint i+1 at ``Tz(d_i) Tx(a_i) Rx(α_i)`` in link
        i (as ``urdf/ur16e.urdf`` does); otherwise :class:`ModelFileError`.
        """
        ch = robot.chain
        order = [k for k in ch.order if ch.qidx[k] >= 0]
        if len(order) != 6:
            raise ModelFileError(f"{robot.urdf_path}: UR IK needs 6 joints, got {len(order)}")
        o = [ch.origin[k] for k in order] + [ch.origin[robot._tool_slot]]
        ik = cls(
            d1=float(o[1][2, 3]),
            a2=float(o[2][0, 3]),
            a3=float(o[3][0, 3]),
            d4=float(o[4][2, 3]),
            d5=float(o[5][2, 3]),
            d6=float(o[6][2, 3]),
            fk=robot.tool_pose,
        )
        rng = np.random.default_rng(0)
        qs = rng.uniform(-np.pi, np.pi, size=(16, 6))
        fk = robot.tool_pose(qs)
        err = max(float(np.abs(ik.dh_fk(qq) - T).max()) for qq, T in zip(qs, fk, strict=True))
        if err > 1e-9:
            raise ModelFileError(
                f"{robot.urdf_path}: the joint origins are not in UR standard-DH form "
                f"(FK differs from DH FK by {err:.3g}); analytic IK is unavailable"
            )
        return ik

    def dh_fk(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Textbook DH forward kinematics of one configuration ``(6,)`` -> ``(4, 4)``."""
        d = (self.d1, 0.0, 0.0, self.d4, self.d5, self.d6)
        a = (0.0, self.a2, self.a3, 0.0, 0.0, 0.0)
        T = np.eye(4)
        for i in range(6):
            T = T @ dh_transform(q[i], d[i], a[i], UR_ALPHA[i])
        return T

    def _candidates(self, T: NDArray[np.float64], tol: float) -> NDArray[np.float64]:
        """The 8 branch solutions (θ1 ±, θ5 ±, θ3 ±) that exist, vectorised: ``(m, 6)``."""
        d1, a2, a3, d4, d5, d6 = self.d1, self.a2, self.a3, self.d4, self.d5, self.d6
        R, p = T[:3, :3], T[:3, 3]
        p05 = p - d6 * R[:, 2]
        r = float(np.hypot(p05[0], p05[1]))
        if r < abs(d4) - tol or r == 0.0:
            return np.zeros((0, 6))
        psi = np.arctan2(p05[1], p05[0])
        phi = np.arccos(np.clip(d4 / r, -1.0, 1.0))
        # θ1 (2) x θ5 (2) branches
        t1 = np.repeat(psi + np.array([phi, -phi]) + np.pi / 2, 2)
        c1, s1 = np.cos(t1), np.sin(t1)
        arg5 = (p[0] * s1 - p[1] * c1 - d4) / d6
        t5 = np.tile([1.0, -1.0], 2) * np.arccos(np.clip(arg5, -1.0, 1.0))
        ok = np.abs(arg5) <= 1.0 + tol
        s5 = np.sin(t5)
        sing = np.abs(s5) < 1e-12
        s5s = np.where(sing, 1.0, s5)
        t6 = np.where(
            sing,
            0.0,
            np.arctan2((-R[0, 1] * s1 + R[1, 1] * c1) / s5s, (R[0, 0] * s1 - R[1, 0] * c1) / s5s),
        )
        zero = np.zeros_like(t1)
        T01 = _dh_batch(t1, d1 + zero, zero, UR_ALPHA[0])
        T45 = _dh_batch(t5, d5 + zero, zero, UR_ALPHA[4])
        T56 = _dh_batch(t6, d6 + zero, zero, UR_ALPHA[5])
        T14 = _inv_h(T01) @ T @ _inv_h(T45 @ T56)  # (4, 4, 4)
        p13 = T14[:, :3, :3] @ np.array([0.0, -d4, 0.0]) + T14[:, :3, 3]
        n13 = np.linalg.norm(p13, axis=1)
        arg3 = (n13 * n13 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
        ok &= (np.abs(arg3) <= 1.0 + tol) & (n13 > 0.0)
        # θ3 (2) branches per (θ1, θ5)
        idx = np.repeat(np.arange(4), 2)
        t3 = np.tile([1.0, -1.0], 4) * np.arccos(np.clip(arg3[idx], -1.0, 1.0))
        n = np.where(n13[idx] > 0.0, n13[idx], 1.0)
        t2 = -np.arctan2(p13[idx, 1], -p13[idx, 0]) + np.arcsin(
            np.clip(a3 * np.sin(t3) / n, -1.0, 1.0)
        )
        z8 = np.zeros(8)
        T13 = _dh_batch(t2, z8, a2 + z8, UR_ALPHA[1]) @ _dh_batch(t3, z8, a3 + z8, UR_ALPHA[2])
        T34 = _inv_h(T13) @ T14[idx]
        t4 = np.arctan2(T34[:, 1, 0], T34[:, 0, 0])
        q = np.stack([t1[idx], t2, t3, t4, t5[idx], t6[idx]], axis=1)
        return q[ok[idx]]

    def solve(self, T: NDArray[np.float64], *, tol: float = _GEOM_TOL) -> NDArray[np.float64]:
        """All verified solutions for flange pose ``T`` (4, 4): ``(n, 6)``, n <= 8, wrapped."""
        cands = self._candidates(T, tol)
        if not len(cands):
            return np.zeros((0, 6))
        q = wrap_angle(cands)
        Tq = self.fk(q)
        ok = (np.abs(Tq[:, :3, 3] - T[:3, 3]).max(axis=1) < 1e3 * tol) & (
            np.abs(Tq[:, :3, :3] - T[:3, :3]).max(axis=(1, 2)) < 1e3 * tol
        )
        q = q[ok]
        keep: list[int] = []
        for i in range(len(q)):
            if all(np.abs(wrap_angle(q[i] - q[k])).max() > 1e-9 for k in keep):
                keep.append(i)
        return q[keep]
