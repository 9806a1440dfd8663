"""Training of the CNN-BiLSTM ensemble (torch): fixed seed, progress bar, best-on-validation.

Every member is trained on the same windows with its own seed (init and
batch order): a deep ensemble. Per batch, each window is turned by a small
random yaw (robustness to the heading estimate) and its history gets
Gaussian sensor noise. After training, the calibration (blend with constant
velocity, spread model) is fitted on the validation windows, each validation
domain weighing the same (:func:`hrc_ompl.forecast.neural.fit_calibration`).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from hrc_ompl.errors import InputError
from hrc_ompl.forecast.data import WindowSet
from hrc_ompl.forecast.features import rot_z, to_heading_frame
from hrc_ompl.forecast.model import Ensemble, ModelConfig, forecast_loss
from hrc_ompl.forecast.neural import CnnBiLstmPredictor, fit_calibration, pick_device

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (defaults build the shipped model)."""

    members: int = 2
    epochs: int = 10
    batch_size: int = 256
    lr: float = 3e-3
    weight_decay: float = 1e-4
    lambda_p: float = 1.0
    lambda_b: float = 1.0
    lambda_sigma: float = 0.05
    yaw_jitter_rad: float = 0.15
    noise_m: float = 0.001
    seed: int = 0
    device: str = "cpu"
    threads: int = 1
    max_minutes: float = 0.0
    calibrate: bool = True

    def __post_init__(self) -> None:
        for name in ("members", "epochs", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("lr", "weight_decay", "lambda_p", "lambda_b", "lambda_sigma",
                     "yaw_jitter_rad", "noise_m", "max_minutes"):  # fmt: skip
            if not math.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise InputError(f"{name} must be finite and >= 0, got {getattr(self, name)}")


def _canonical(ws: WindowSet) -> tuple[torch.Tensor, torch.Tensor]:
    """Windows in the heading frame of their last history frame, as float32 tensors."""
    from hrc_ompl.forecast.base import impute_history

    hist = ws.histories
    if not ws.masks.all():
        hist = np.stack([impute_history(h, m) for h, m in zip(hist, ws.masks, strict=True)])
    canon, origin, R = to_heading_frame(hist)
    fut = np.einsum("nhjb,nba->nhja", ws.futures - origin[:, None, None, :], R)
    return torch.as_tensor(canon, dtype=torch.float32), torch.as_tensor(fut, dtype=torch.float32)


def _augment(h: torch.Tensor, f: torch.Tensor, cfg: TrainConfig, gen: torch.Generator):
    B = h.shape[0]
    if cfg.yaw_jitter_rad > 0:
        yaw = (torch.rand(B, generator=gen) * 2 - 1) * cfg.yaw_jitter_rad
        R = torch.as_tensor(rot_z(yaw.numpy()), dtype=h.dtype)
        h = torch.einsum("ntjb,nab->ntja", h, R)
        f = torch.einsum("nhjb,nab->nhja", f, R)
    if cfg.noise_m > 0:
        h = h + torch.randn(h.shape, generator=gen) * cfg.noise_m
    return h, f


def _eval_loss(model, h, f, cfg: TrainConfig, device) -> float:
    model.eval()
    tot, n = 0.0, 0
    with torch.inference_mode():
        for s in range(0, len(h), 1024):
            out = model(h[s : s + 1024].to(device))
            loss, _ = forecast_loss(out, f[s : s + 1024].to(device), lambda_p=cfg.lambda_p,
                                    lambda_b=cfg.lambda_b, lambda_sigma=0.0)  # fmt: skip
            k = min(1024, len(h) - s)
            tot += float(loss) * k
            n += k
    return tot / max(n, 1)


def train(
    train_set: WindowSet,
    val_set: WindowSet,
    *,
    config: TrainConfig | None = None,
    model_config: ModelConfig | None = None,
    progress: bool = True,
    calibration_sets: dict[str, WindowSet] | None = None,
) -> tuple[CnnBiLstmPredictor, dict]:
    """Train an ensemble; returns the calibrated predictor and a history dict.

    The history holds per member and epoch the training loss and validation
    loss (paper loss, no NLL); each member keeps its best-validation weights.
    ``calibration_sets`` (``{domain: WindowSet}``, default ``{"val": val_set}``)
    are the validation windows the calibration is fitted on.
    """
    config = config or TrainConfig()
    model_config = model_config or ModelConfig()
    if len(train_set) == 0 or len(val_set) == 0:
        raise InputError("train_set and val_set must both hold windows")
    old_threads = torch.get_num_threads()
    if config.threads > 0:
        torch.set_num_threads(config.threads)
    # Denormal floats make the LSTM backward pass ~6x slower on CPU: flush them while
    # training (torch has no getter; its default, restored after, is off).
    torch.set_flush_denormal(True)
    try:
        return _train(train_set, val_set, config, model_config, progress, calibration_sets)
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(old_threads)


def _train(train_set, val_set, config, model_config, progress, calibration_sets):
    from tqdm.auto import tqdm

    device = pick_device(config.device)
    torch.manual_seed(config.seed)
    h_tr, f_tr = _canonical(train_set)
    h_va, f_va = _canonical(val_set)
    ensemble = Ensemble(model_config, members=config.members)
    hist: dict = {"members": [], "config": asdict(config), "model_config": asdict(model_config),
                  "n_train": len(train_set), "n_val": len(val_set)}  # fmt: skip
    t0 = time.monotonic()
    budget_s = config.max_minutes * 60.0 if config.max_minutes > 0 else math.inf
    steps_per_epoch = math.ceil(len(h_tr) / config.batch_size)
    for k, member in enumerate(ensemble.members):
        gen = torch.Generator().manual_seed(config.seed * 1000 + k)
        torch.manual_seed(config.seed * 1000 + k)
        member.__init__(model_config)  # fresh init under this member's seed
        member.to(device)
        opt = torch.optim.AdamW(member.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        total_steps = steps_per_epoch * config.epochs
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=config.lr, total_steps=total_steps,
                                                    pct_start=0.15)  # fmt: skip
        best, best_state, rec = math.inf, None, []
        member_budget = (budget_s - (time.monotonic() - t0)) / (config.members - k)
        t_member = time.monotonic()
        bar = tqdm(total=total_steps, desc=f"member {k + 1}/{config.members}", disable=not progress,
                   leave=True)  # fmt: skip
        for epoch in range(config.epochs):
            member.train()
            perm = torch.randperm(len(h_tr), generator=gen)
            run, nb = 0.0, 0
            for s in range(0, len(perm), config.batch_size):
                idx = perm[s : s + config.batch_size]
                hb, fb = _augment(h_tr[idx], f_tr[idx], config, gen)
                out = member(hb.to(device))
                loss, parts = forecast_loss(out, fb.to(device), lambda_p=config.lambda_p,
                                            lambda_b=config.lambda_b,
                                            lambda_sigma=config.lambda_sigma)  # fmt: skip
                opt.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(member.parameters(), 1.0)
                opt.step()
                sched.step()
                run += parts["total"]
                nb += 1
                bar.update(1)
                bar.set_postfix(loss=f"{run / nb:.4f}")
            val = _eval_loss(member, h_va, f_va, config, device)
            rec.append({"epoch": epoch + 1, "train": run / nb, "val": val})
            log.info("member %d epoch %d train %.4f val %.4f", k + 1, epoch + 1, run / nb, val)
            if val < best:
                best = val
                best_state = {n: v.detach().clone() for n, v in member.state_dict().items()}
            if time.monotonic() - t_member > member_budget:
                log.warning("member %d: time budget reached after %d epochs", k + 1, epoch + 1)
                break
        bar.close()
        member.load_state_dict(best_state)
        hist["members"].append({"epochs": rec, "best_val": best})
    predictor = CnnBiLstmPredictor(ensemble.cpu(), device="cpu")
    if config.calibrate:
        cal = fit_calibration(predictor, calibration_sets or {"val": val_set})
        predictor.calibration = cal
        hist["calibration"] = cal.to_dict()
    hist["train_minutes"] = (time.monotonic() - t0) / 60.0
    return predictor, hist
