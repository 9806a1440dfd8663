"""The CNN-BiLSTM forecaster network (torch).

Shapes (B = batch, T = 30 history frames, H = 10 forecast frames)::

    history (B, T, 15, 3)  heading frame, origin at the last observed L3
      -> features (B, T, 87)        14 bone unit vectors + 15 displacements / disp_scale
      -> Conv1d k=5, stride 2       (B, C, T/2)           local motion patterns
      -> 2-layer BiLSTM             (B, T/2, 2*hidden)
      -> [last step, first step, last frame features]  (B, 4*hidden + 87)
      -> FC decoder                 (B, H, 45 + 42 + 15)
      -> displacements (B, H, 15, 3): damped last velocity + residual
         bone directions (B, H, 14, 3): last directions + residual, normalised
         log sigma (B, H, 15): per-joint, per-axis error scale (uncertainty head)
      -> positions (B, H, 15, 3): root path = running sum of L3 displacements,
         joints hung off the root along the bone directions with the person's
         bone lengths (median over the history).

The residual form (a learned per-step damping of the last velocity, the last
bone directions) starts training at a good baseline and lets the network
spend its capacity on what baselines miss.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torch import nn

from hrc_ompl.errors import InputError
from hrc_ompl.human import BONES, N_BONES, N_JOINTS, ROOT

N_FEATURES = 3 * N_BONES + 3 * N_JOINTS


@dataclass(frozen=True)
class ModelConfig:
    """Network size. Defaults: ~0.3 M parameters per member (about 1.2 MB float32)."""

    history: int = 30
    horizon: int = 10
    conv_channels: int = 64
    conv_kernel: int = 5
    conv_stride: int = 2
    hidden: int = 48
    layers: int = 2
    decoder: int = 160
    dropout: float = 0.1
    disp_scale_m: float = 0.05
    init_damping: float = 0.8

    def __post_init__(self) -> None:
        for name in ("history", "horizon", "conv_channels", "conv_kernel", "conv_stride",
                     "hidden", "layers", "decoder"):  # fmt: skip
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.dropout < 1.0:
            raise InputError(f"dropout must be in [0, 1), got {self.dropout}")
        if not 0.0 < self.init_damping < 1.0:
            raise InputError(f"init_damping must be in (0, 1), got {self.init_damping}")
        if self.disp_scale_m <= 0:
            raise InputError(f"disp_scale_m must be > 0, got {self.disp_scale_m}")

    def to_dict(self) -> dict:
        return asdict(self)


def torch_features(hist: torch.Tensor, disp_scale_m: float):
    """hist ``(B, T, 15, 3)`` -> features (B,T,87), dirs (B,T,14,3), lengths (B,T,14), disp."""
    bones = hist[..., BONES[:, 1], :] - hist[..., BONES[:, 0], :]
    lengths = torch.linalg.vector_norm(bones, dim=-1)
    dirs = bones / lengths.clamp_min(1e-9).unsqueeze(-1)
    disp = torch.zeros_like(hist)
    disp[:, 1:] = hist[:, 1:] - hist[:, :-1]
    B, T = hist.shape[:2]
    x = torch.cat([dirs.reshape(B, T, -1), (disp / disp_scale_m).reshape(B, T, -1)], dim=-1)
    return x, dirs, lengths, disp


def torch_positions_from_bones(root: torch.Tensor, bones: torch.Tensor) -> torch.Tensor:
    """root ``(..., 3)``, bones ``(..., 14, 3)`` -> ``(..., 15, 3)`` (differentiable)."""
    joints: list[torch.Tensor | None] = [None] * N_JOINTS
    joints[ROOT] = root
    for k, (parent, child) in enumerate(BONES.tolist()):
        joints[child] = joints[parent] + bones[..., k, :]
    return torch.stack(joints, dim=-2)


class CnnBiLstm(nn.Module):
    """One forecaster network (see the module docstring for the shapes)."""

    def __init__(self, cfg: ModelConfig = ModelConfig()) -> None:
        super().__init__()
        self.cfg = cfg
        c, h = cfg.conv_channels, cfg.hidden
        self.conv = nn.Conv1d(N_FEATURES, c, cfg.conv_kernel, stride=cfg.conv_stride,
                              padding=cfg.conv_kernel // 2)  # fmt: skip
        self.act = nn.GELU()
        self.lstm = nn.LSTM(c, h, num_layers=cfg.layers, batch_first=True, bidirectional=True,
                            dropout=cfg.dropout if cfg.layers > 1 else 0.0)  # fmt: skip
        self.n_out = 3 * N_JOINTS + 3 * N_BONES + N_JOINTS
        self.decoder = nn.Sequential(
            nn.Linear(4 * h + N_FEATURES, cfg.decoder), nn.GELU(), nn.Dropout(cfg.dropout),
            nn.Linear(cfg.decoder, cfg.horizon * self.n_out),
        )  # fmt: skip
        # residual outputs start near zero: the network starts as damped velocity
        with torch.no_grad():
            self.decoder[-1].weight.mul_(0.1)
            self.decoder[-1].bias.zero_()
        k = torch.arange(1, cfg.horizon + 1, dtype=torch.float32)
        g = torch.full_like(k, cfg.init_damping) ** k
        self.damping_logit = nn.Parameter(torch.log(g / (1 - g)))
        self.log_sigma_bias = nn.Parameter(
            torch.log(0.02 + 0.03 * k).unsqueeze(-1).repeat(1, N_JOINTS)
        )

    def core(self, x: torch.Tensor, dirs_last: torch.Tensor, disp_last: torch.Tensor):
        """Network proper: features ``(B, T, 87)``, last bone directions ``(B, 14, 3)`` and
        last displacements ``(B, 15, 3)`` -> per-step displacements ``(B, H, 15, 3)``,
        unit bone directions ``(B, H, 14, 3)``, log sigma ``(B, H, 15)``."""
        cfg = self.cfg
        B = x.shape[0]
        z = self.act(self.conv(x.transpose(1, 2))).transpose(1, 2)  # (B, T', C)
        o, _ = self.lstm(z)  # (B, T', 2h)
        y = self.decoder(torch.cat([o[:, -1], o[:, 0], x[:, -1]], dim=-1))
        y = y.view(B, cfg.horizon, self.n_out)
        n_d, n_b = 3 * N_JOINTS, 3 * N_BONES
        d_res = y[..., :n_d].reshape(B, cfg.horizon, N_JOINTS, 3) * cfg.disp_scale_m
        b_res = y[..., n_d : n_d + n_b].reshape(B, cfg.horizon, N_BONES, 3)
        log_sigma = y[..., n_d + n_b :] + self.log_sigma_bias
        gamma = torch.sigmoid(self.damping_logit).view(1, -1, 1, 1)
        step = disp_last[:, None] * gamma + d_res
        d = dirs_last[:, None] + b_res
        d = d / torch.linalg.vector_norm(d, dim=-1, keepdim=True).clamp_min(1e-6)
        return step, d, log_sigma

    def forward(self, hist: torch.Tensor) -> dict[str, torch.Tensor]:
        """hist ``(B, T, 15, 3)`` (heading frame, origin at the last L3) -> dict of outputs.

        ``pos`` (B, H, 15, 3) rebuilt from the root, ``pos_disp`` (B, H, 15, 3)
        from summed joint displacements, ``dirs`` (B, H, 14, 3), ``log_sigma`` (B, H, 15).
        """
        x, dirs, lengths, disp = torch_features(hist, self.cfg.disp_scale_m)
        step, d, log_sigma = self.core(x, dirs[:, -1], disp[:, -1])
        L = lengths.median(dim=1).values  # (B, 14) the person's bone lengths
        root = torch.cumsum(step[:, :, ROOT], dim=1)  # origin = current L3
        pos = torch_positions_from_bones(root, d * L[:, None, :, None])
        pos_disp = hist[:, -1:] + torch.cumsum(step, dim=1)
        return {"pos": pos, "pos_disp": pos_disp, "dirs": d, "log_sigma": log_sigma}


class Ensemble(nn.Module):
    """K independently trained members; ``forward`` stacks their outputs on a new axis 0."""

    def __init__(self, cfg: ModelConfig = ModelConfig(), members: int = 1) -> None:
        super().__init__()
        if members < 1:
            raise InputError(f"members must be >= 1, got {members}")
        self.cfg = cfg
        self.members = nn.ModuleList([CnnBiLstm(cfg) for _ in range(members)])

    def forward(self, hist: torch.Tensor) -> dict[str, torch.Tensor]:
        outs = [m(hist) for m in self.members]
        return {k: torch.stack([o[k] for o in outs]) for k in outs[0]}

    def raw(self, hist: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Inference fast path: features once, every member's :meth:`CnnBiLstm.core`.

        Returns root steps ``(K, B, H, 3)``, bone directions ``(K, B, H, 14, 3)``
        and log sigma ``(K, B, H, 15)``; positions are rebuilt by the caller.
        """
        x, dirs, _, disp = torch_features(hist, self.cfg.disp_scale_m)
        outs = [m.core(x, dirs[:, -1], disp[:, -1]) for m in self.members]
        return (torch.stack([o[0][:, :, ROOT] for o in outs]), torch.stack([o[1] for o in outs]),
                torch.stack([o[2] for o in outs]))  # fmt: skip


def forecast_loss(
    out: dict[str, torch.Tensor], future: torch.Tensor, *, lambda_p: float = 1.0,
    lambda_b: float = 1.0, lambda_sigma: float = 0.05, pos_scale_m: float = 0.1,
) -> tuple[torch.Tensor, dict[str, float]]:  # fmt: skip
    """λ_p·MSE(positions) + λ_b·(1 − cos(bone directions)) (+ a small uncertainty NLL).

    future ``(B, H, 15, 3)`` in the same frame as ``out``. Positions are
    compared in units of ``pos_scale_m`` (MSE of the root-rebuilt poses plus
    half that of the displacement-summed ones), horizon step k weighted by
    k^-1.5 (normalised to mean 1). The NLL term trains only the
    sigma head (the mean is detached), so the mean is fitted by the paper's
    loss alone.
    """
    s2 = pos_scale_m**2
    H = future.shape[1]
    # per-step weights 1/k^1.5 (mean 1): errors grow ~k^1.3, so without them the
    # 100 ms step gets almost no gradient
    w = torch.arange(1, H + 1, dtype=future.dtype, device=future.device) ** -1.5
    w = (w / w.mean()).view(1, H, 1)
    mse_p = (((out["pos"] - future) ** 2).sum(-1) * w).mean() / s2
    mse_d = (((out["pos_disp"] - future) ** 2).sum(-1) * w).mean() / s2
    fb = future[..., BONES[:, 1], :] - future[..., BONES[:, 0], :]
    fb = fb / torch.linalg.vector_norm(fb, dim=-1, keepdim=True).clamp_min(1e-9)
    cos = (out["dirs"] * fb).sum(-1)
    l_b = (1.0 - cos).mean()
    e2 = ((out["pos"].detach() - future) ** 2).sum(-1)
    ls = out["log_sigma"]
    nll = (3.0 * ls + 0.5 * e2 * torch.exp(-2.0 * ls)).mean()
    total = lambda_p * (mse_p + 0.5 * mse_d) + lambda_b * l_b + lambda_sigma * nll
    parts = {"mse_pos": mse_p, "mse_disp": mse_d, "one_minus_cos": l_b, "nll": nll, "total": total}
    return total, {k: float(v.detach()) for k, v in parts.items()}
