"""Batched forward kinematics on torch tensors (CPU or GPU), same numbers as numpy.

Torch-only module: importing it imports torch; :mod:`hrc_ompl.robot` loads it
lazily from :meth:`~hrc_ompl.robot.model.RobotModel.torch_kinematics`.
"""

from __future__ import annotations

import numpy as np
import torch

from hrc_ompl.errors import InputError
from hrc_ompl.robot.chain import FIXED, PRISMATIC, REVOLUTE_Z, KinematicChain

__all__ = ["TorchKinematics"]


class TorchKinematics:
    """FK of a :class:`KinematicChain` on ``device`` in ``dtype`` (default float64).

    Attributes
    ----------
    capsule_radii : (L,) tensor
        Capsule radii (m) on ``device``.
    """

    def __init__(
        self,
        chain: KinematicChain,
        *,
        device: torch.device | str | None = None,
        dtype: torch.dtype | None = None,
        tool_link: str = "tool0",
    ) -> None:
        self.chain = chain
        self.device = torch.device("cpu" if device is None else device)
        self.dtype = torch.float64 if dtype is None else dtype
        kw = {"device": self.device, "dtype": self.dtype}
        self._origin = torch.as_tensor(chain.origin, **kw)
        self._axis = torch.as_tensor(chain.axis, **kw)
        self._cap_local = torch.as_tensor(chain.cap_local, **kw)
        self.capsule_radii = torch.as_tensor(chain.cap_radius, **kw)
        self._cap_link = torch.as_tensor(chain.cap_link, device=self.device)
        self._tool = chain.slot(tool_link)
        self._order = [int(k) for k in chain.order]
        self._cap_order = [int(k) for k in chain.needed_for(chain.cap_link)]
        self._tool_order = [int(k) for k in chain.needed_for(np.array([self._tool]))]

    def _q(self, q) -> torch.Tensor:
        q = torch.as_tensor(q, device=self.device, dtype=self.dtype)
        n = self.chain.n_joints
        if q.ndim == 1 and q.shape[0] == n:
            q = q[None]
        if q.ndim != 2 or q.shape[1] != n:
            raise InputError(f"q must have shape ({n},) or (B, {n}), got {tuple(q.shape)}")
        if not bool(torch.isfinite(q).all()):
            bad = int((~torch.isfinite(q)).sum())
            raise InputError(f"q contains {bad} NaN/inf value(s)")
        return q

    def _poses(self, q: torch.Tensor, order: list[int]) -> dict[int, torch.Tensor]:
        ch = self.chain
        B = q.shape[0]
        poses: dict[int, torch.Tensor] = {}
        eye = torch.eye(4, device=self.device, dtype=self.dtype)
        for k in order:
            p = int(ch.parent[k])
            A = self._origin[k].expand(B, 4, 4) if p < 0 else poses[p] @ self._origin[k]
            t = int(ch.jtype[k])
            if t == FIXED:
                poses[k] = A
                continue
            x = q[:, int(ch.qidx[k])]
            J = eye.repeat(B, 1, 1)
            if t == PRISMATIC:
                J[:, :3, 3] = x[:, None] * self._axis[k]
            elif t == REVOLUTE_Z:
                c, s = torch.cos(x), torch.sin(x)
                J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1] = c, -s, s, c
            else:
                u = self._axis[k]
                c, s = torch.cos(x)[:, None, None], torch.sin(x)[:, None, None]
                zero = torch.zeros((), device=self.device, dtype=self.dtype)
                ux = torch.stack(
                    [
                        torch.stack([zero, -u[2], u[1]]),
                        torch.stack([u[2], zero, -u[0]]),
                        torch.stack([-u[1], u[0], zero]),
                    ]
                )
                J[:, :3, :3] = c * eye[:3, :3] + s * ux + (1.0 - c) * torch.outer(u, u)
            poses[k] = A @ J
        return poses

    def link_poses(self, q) -> torch.Tensor:
        """q (B, n) | (n,) -> (B, K, 4, 4) world-from-link transforms."""
        q = self._q(q)
        poses = self._poses(q, self._order)
        return torch.stack([poses[k] for k in range(len(self.chain.link_names))], dim=1)

    def capsules(self, q) -> torch.Tensor:
        """q (B, n) | (n,) -> (B, L, 2, 3) world capsule segment end points (m)."""
        q = self._q(q)
        poses = self._poses(q, self._cap_order)
        P = torch.stack([poses[int(k)] for k in self.chain.cap_link], dim=1)  # (B, L, 4, 4)
        return (
            torch.einsum("blij,lej->blei", P[..., :3, :3], self._cap_local) + P[:, :, None, :3, 3]
        )

    def tool_pose(self, q) -> torch.Tensor:
        """q (B, n) | (n,) -> (B, 4, 4) world pose of the tool link."""
        q = self._q(q)
        return self._poses(q, self._tool_order)[self._tool]
