"""Torch backend of the risk field (CPU or CUDA), float64 for 1e-6 agreement.

Dense evaluation (every sample against every human capsule, chunked over
configurations): on a GPU the broad phase costs more than it saves, and it
never changes the result, so ``broad_phase`` is ignored here. Imported only
when ``backend="torch"`` is used, so ``import hrc_ompl.risk`` stays torch-free.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from hrc_ompl.risk._geom import SEG_EPS_M2
from hrc_ompl.risk.config import (
    AXIS_EPS_M,
    FRAME_HINT,
    FRAME_HINT2,
    FRAME_PARALLEL_EPS,
    PHI_OVERLAP,
)

#: Elements (configs x samples x capsules) per chunk.
_BLOCK = 1 << 22


def default_device() -> torch.device:
    """CUDA when available, else CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


class TorchField:
    """Per-field torch state: human capsules and the sample pattern on ``device``."""

    def __init__(self, field, device=None) -> None:
        self.device = torch.device(device) if device is not None else default_device()
        h = field._h
        kw = {"dtype": torch.float64, "device": self.device}
        self.a = torch.as_tensor(h.a, **kw)  # (S, K, 3)
        self.u = torch.as_tensor(h.b - h.a, **kw)
        len2 = (self.u * self.u).sum(-1)
        self.inv = torch.where(len2 > SEG_EPS_M2, 1.0 / len2.clamp_min(SEG_EPS_M2), 0.0)
        self.r = torch.as_tensor(h.r, **kw)  # (S, K)
        self.w = torch.as_tensor(h.w, **kw)  # (S,)
        self.rrad = torch.as_tensor(field._rrad, **kw)  # (L,)
        self.pattern = torch.as_tensor(field._pattern, **kw)  # (P, 4)
        self.h1 = torch.as_tensor(FRAME_HINT, **kw)
        self.h2 = torch.as_tensor(FRAME_HINT2, **kw)
        self.d_th = float(field.config.d_th_m)

    def samples(self, caps: torch.Tensor) -> torch.Tensor:
        """``(B, L*P, 3)`` surface samples (same construction as numpy)."""
        a, b = caps[..., 0, :], caps[..., 1, :]
        v = b - a
        n = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
        zup = torch.zeros_like(v)
        zup[..., 2] = 1.0
        u = torch.where(n > AXIS_EPS_M, v / n.clamp_min(AXIS_EPS_M), zup)
        c1 = torch.linalg.cross(u, self.h1.expand_as(u))
        n1 = torch.linalg.vector_norm(c1, dim=-1, keepdim=True)
        c2 = torch.linalg.cross(u, self.h2.expand_as(u))
        n2 = torch.linalg.vector_norm(c2, dim=-1, keepdim=True)
        e1 = torch.where(n1 > FRAME_PARALLEL_EPS, c1 / n1.clamp_min(1e-300), c2 / n2)
        e2 = torch.linalg.cross(u, e1)
        t, c, s, w = (self.pattern[:, i][None, None, :, None] for i in range(4))
        r = self.rrad[None, :, None, None]
        pts = (
            a[:, :, None]
            + t * v[:, :, None]
            + r * (c * e1[:, :, None] + s * e2[:, :, None] + w * u[:, :, None])
        )
        return pts.reshape(caps.shape[0], -1, 3)

    def per_step_tensor(self, caps: torch.Tensor, steps: torch.Tensor | None = None):
        """``(B, S)`` weighted per-step risk from capsules ``(B, L, 2, 3)`` on ``device``."""
        n_b = caps.shape[0]
        n_s, n_k = self.r.shape
        n_j = self.rrad.shape[0] * self.pattern.shape[0]
        out = torch.zeros((n_b, n_s), dtype=torch.float64, device=self.device)
        chunk = max(1, _BLOCK // (n_j * n_k * n_s))
        scale = 0.5 * math.pi / self.d_th
        for b0 in range(0, n_b, chunk):
            p = self.samples(caps[b0 : b0 + chunk])  # (n, J, 3)
            wv = p[:, None, :, None, :] - self.a[None, :, None, :, :]  # (n, S, J, K, 3)
            uu = self.u[None, :, None]
            t = ((wv * uu).sum(-1) * self.inv[None, :, None]).clamp(0.0, 1.0)
            e = wv - t[..., None] * uu
            d = torch.linalg.vector_norm(e, dim=-1) - self.r[None, :, None]  # (n, S, J, K)
            val = torch.cos(scale * d.clamp(0.0, self.d_th))
            val = torch.where(d >= self.d_th, 0.0, val)
            val = torch.where(d < 0.0, PHI_OVERLAP, val)
            u_s = val.sum(dim=(2, 3)) * self.w[None]
            if steps is not None:
                sel = steps[b0 : b0 + chunk]
                keep = torch.arange(n_s, device=self.device)[None] == sel[:, None]
                u_s = torch.where(keep, u_s, 0.0)
            out[b0 : b0 + chunk] = u_s
        return out

    def per_step(self, caps: np.ndarray, steps: np.ndarray | None = None) -> np.ndarray:
        """Numpy in, numpy out (the one torch/numpy conversion point)."""
        c = torch.as_tensor(caps, dtype=torch.float64, device=self.device)
        st = None if steps is None else torch.as_tensor(steps, device=self.device)
        return self.per_step_tensor(c, st).cpu().numpy()
