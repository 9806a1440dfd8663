"""The CNN-BiLSTM predictor (torch): checkpoints, ensemble mean and calibrated spread.

A checkpoint is a plain dict saved with :func:`torch.save` and read back with
``torch.load(..., weights_only=True)`` (no pickled code is executed)::

    {"format": "hrc_ompl.forecast/1", "model_config": {...}, "members": K,
     "state_dict": {...}, "calibration": {"blend": [H], "spread_weights": [H][3]} or None,
     "meta": {...}}

Mean: the ensemble mean (mean root path, mean bone directions, the person's
bone lengths), optionally blended per step with constant velocity
(``blend[h]`` = weight of the network), in root-path / bone-direction space
so the bone lengths stay the observed person's.

Spread: each member predicts a per-axis error scale (its uncertainty head);
the ensemble's variance is the mean member variance plus the members'
disagreement (``sigma``). Trained on mostly procedural motion, that head is
over-confident on unfamiliar real motion, so the shipped spread is a
recalibration fitted on validation windows (:func:`fit_calibration`)::

    spread[h, j]^2 = w[h,0]^2 sigma^2 + w[h,1]^2 |mean - CV|^2 + w[h,2]^2 |CV - ZV|^2
                     + w[h,3]^2 acc_rms^2

(CV, ZV: the constant- and zero-velocity forecasts of the joint; acc_rms:
its RMS frame-to-frame acceleration over the last second): the
weights minimise a Gaussian NLL, then are scaled so the 2-sigma ball holds
92 % of the true joints, each validation domain (procedural, real) weighing
the same.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray

from hrc_ompl.errors import InputError, ModelFileError
from hrc_ompl.forecast.base import (
    ConstantVelocityPredictor,
    Forecast,
    _PredictorBase,
    check_history,
    impute_history,
)
from hrc_ompl.forecast.features import from_heading_frame, to_heading_frame
from hrc_ompl.forecast.model import Ensemble, ModelConfig
from hrc_ompl.human import ROOT, bone_vectors, positions_from_bones

log = logging.getLogger(__name__)

FORMAT = "hrc_ompl.forecast/1"
#: fraction of true joints the 2-sigma ball should hold on validation data
TARGET_COVERAGE_2SIGMA = 0.92


def pick_device(device: str | None = None) -> torch.device:
    """``"auto"``/None -> CUDA when present, else CPU; otherwise the named device."""
    if device in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


@dataclass(frozen=True)
class Calibration:
    """Post-hoc calibration fitted on validation windows (see the module docstring).

    blend: ``(H,)`` weight of the network in the mean (the rest on constant velocity);
    spread_weights: ``(H, 4)`` weights of the spread features (:func:`_spread_features`).
    """

    blend: tuple[float, ...]
    spread_weights: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        b = np.asarray(self.blend, dtype=float)
        w = np.asarray(self.spread_weights, dtype=float)
        if b.ndim != 1 or w.shape != (b.shape[0], N_SPREAD_FEATURES):
            raise InputError(
                f"blend must be (H,) and spread_weights (H, {N_SPREAD_FEATURES}), "
                f"got {b.shape}, {w.shape}"
            )
        if np.any((b < 0) | (b > 1)) or np.any(w < 0) or not np.all(np.isfinite(w)):
            raise InputError("blend must be in [0, 1] and spread_weights finite and >= 0")

    def to_dict(self) -> dict:
        return {"blend": [float(x) for x in self.blend],
                "spread_weights": [[float(x) for x in r] for r in self.spread_weights]}  # fmt: skip

    @classmethod
    def from_dict(cls, d: dict) -> Calibration:
        return cls(tuple(d["blend"]), tuple(tuple(r) for r in d["spread_weights"]))


def _baselines(hs: NDArray, horizon: int) -> tuple[NDArray, NDArray]:
    """Constant- and zero-velocity forecasts ``(N, H, 15, 3)`` of clean histories."""
    k = np.arange(1, horizon + 1, dtype=np.float64)[None, :, None, None]
    zv = np.repeat(hs[:, -1:], horizon, axis=1)
    cv = hs[:, -1:] + k * (hs[:, -1] - hs[:, -2])[:, None]
    return cv, zv


def _unit(v: NDArray) -> NDArray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


class CnnBiLstmPredictor(_PredictorBase):
    """The paper's CNN-BiLSTM behind the :class:`~hrc_ompl.forecast.base.Predictor` interface.

    Parameters
    ----------
    model : an :class:`~hrc_ompl.forecast.model.Ensemble` (K >= 1 members).
    calibration : :class:`Calibration` (blend with constant velocity, spread
        model) or None (network mean, raw sigma as spread).
    strict : a history shorter than ``model.cfg.history`` raises
        :class:`InputError` instead of falling back to ``fallback``.
    fallback : predictor used for short histories (default constant velocity).
    device : torch device name (default: CPU; "auto" picks CUDA when present).
    """

    name = "cnn_bilstm"

    def __init__(
        self,
        model: Ensemble,
        *,
        calibration: Calibration | None = None,
        strict: bool = False,
        fallback: _PredictorBase | None = None,
        device: str | None = "cpu",
        meta: dict | None = None,
    ) -> None:
        self.device = pick_device(device)
        self.model = model.to(self.device).eval()
        self.cfg: ModelConfig = model.cfg
        self.horizon = self.cfg.horizon
        self.history_frames = self.cfg.history
        self.min_history = self.cfg.history
        self.strict = bool(strict)
        self.fallback = fallback or ConstantVelocityPredictor(self.horizon)
        if calibration is not None and len(calibration.blend) != self.horizon:
            raise InputError(
                f"calibration must have {self.horizon} steps, got {len(calibration.blend)}"
            )
        self.calibration = calibration
        self.meta = dict(meta or {})
        if len(model.members) > 1:
            self.name = f"cnn_bilstm_x{len(model.members)}"

    # ------------------------------------------------------------------ interface
    def predict(self, history: NDArray, mask: NDArray | None = None) -> Forecast:
        """history ``(T, 15, 3)``, mask ``(T, 15)`` -> Forecast (mean (H,15,3), spread (H,15)).

        Uses the last ``history_frames`` frames; a shorter history falls back
        to ``fallback`` with a warning (or raises with ``strict=True``).
        """
        h, m = check_history(history, mask)
        if h.shape[0] < self.history_frames:
            return self._short(h, m)
        h, m = h[-self.history_frames :], m[-self.history_frames :]
        return self._forecasts(impute_history(h, m)[None])[0]

    def predict_batch(self, histories: NDArray, masks: NDArray | None = None) -> list[Forecast]:
        """histories ``(N, T, 15, 3)``, masks ``(N, T, 15)`` -> N forecasts (one network call)."""
        hs = np.asarray(histories, dtype=np.float64)
        if hs.ndim != 4:
            raise InputError(f"histories must have shape (N, T, 15, 3), got {hs.shape}")
        if hs.shape[1] < self.history_frames:
            return [
                self.predict(hs[i], None if masks is None else masks[i]) for i in range(len(hs))
            ]
        n = self.history_frames
        ms = None if masks is None else np.asarray(masks, dtype=bool)[:, -n:]
        clean = []
        for i in range(len(hs)):
            h, m = check_history(hs[i, -n:], None if ms is None else ms[i])
            clean.append(impute_history(h, m))
        if not clean:
            return []
        return self._forecasts(np.stack(clean))

    def predict_array(self, hs: NDArray) -> NDArray[np.float64]:
        """Clean histories ``(N, 30, 15, 3)`` -> means ``(N, H, 15, 3)``."""
        return self.predict_with_sigma(hs)[0]

    # ------------------------------------------------------------------ internals
    def _short(self, h: NDArray, m: NDArray) -> Forecast:
        msg = f"history has {h.shape[0]} frames; the CNN-BiLSTM needs {self.history_frames}"
        if self.strict:
            raise InputError(msg + " (strict=True)")
        log.warning("%s; falling back to %s", msg, self.fallback.name)
        return self.fallback.predict(h, m)

    @torch.inference_mode()
    def network(self, hs: NDArray, *, with_sigma: bool = True) -> tuple[NDArray, NDArray | None]:
        """Ensemble output on clean histories ``(N, T, 15, 3)``: mean ``(N, H, 15, 3)``
        (world frame) and sigma ``(N, H, 15)`` (per axis, metres; None unless
        ``with_sigma``), before calibration."""
        canon, origin, R = to_heading_frame(hs)
        x = torch.as_tensor(canon, dtype=torch.float32, device=self.device)
        steps, dirs, log_sigma = self.model.raw(x)
        steps = steps.double().cpu().numpy()  # (K, N, H, 3) root displacement per step
        dirs = dirs.double().cpu().numpy()  # (K, N, H, 14, 3)
        sig = np.exp(log_sigma.double().cpu().numpy())  # (K, N, H, 15)
        bl = np.median(np.linalg.norm(bone_vectors(canon), axis=-1), axis=1)  # (N, 14)
        root = np.cumsum(steps, axis=2)  # origin = the current L3
        # ensemble mean: mean root path, mean bone directions, the person's bone lengths
        mean = positions_from_bones(
            root.mean(axis=0), _unit(dirs.mean(axis=0)) * bl[:, None, :, None]
        )
        if not with_sigma:
            return from_heading_frame(mean, origin, R), None
        pos = positions_from_bones(root, dirs * bl[None, :, None, :, None])  # (K, N, H, 15, 3)
        var = (sig**2).mean(axis=0) + (np.sum((pos - mean[None]) ** 2, axis=-1) / 3.0).mean(axis=0)
        return from_heading_frame(mean, origin, R), np.sqrt(var)

    def predict_with_spread(self, hs: NDArray) -> tuple[NDArray, NDArray]:
        """Calibrated mean ``(N, H, 15, 3)`` and spread ``(N, H, 15)`` of clean histories."""
        cal = self.calibration
        # the network's own sigma is only computed when the spread model uses it
        need = cal is None or any(w[0] > 0 for w in cal.spread_weights)
        mean, sigma = self.network(hs, with_sigma=need)
        if cal is None:
            return mean, sigma
        if sigma is None:
            sigma = np.zeros(mean.shape[:-1])
        cv, zv = _baselines(hs, self.horizon)
        a = np.asarray(cal.blend)[None, :, None]
        if np.any(a < 1.0):
            bl = np.median(np.linalg.norm(bone_vectors(hs), axis=-1), axis=1)  # (N, 14)
            root = a * mean[:, :, ROOT] + (1 - a) * cv[:, :, ROOT]
            d = _unit(a[..., None] * _unit(bone_vectors(mean)) + (1 - a[..., None]) * _unit(
                bone_vectors(cv)))  # fmt: skip
            mean = positions_from_bones(root, d * bl[:, None, :, None])
        return mean, spread_from_features(cal, _spread_features(hs, mean, sigma, cv, zv))

    def predict_with_sigma(self, hs: NDArray) -> tuple[NDArray, NDArray]:
        """Alias of :meth:`predict_with_spread` (calibrated mean and spread)."""
        return self.predict_with_spread(hs)

    def _forecasts(self, hs: NDArray) -> list[Forecast]:
        mean, spread = self.predict_with_spread(hs)
        return [
            Forecast(mean=mean[i], spread=spread[i], source=self.name) for i in range(len(mean))
        ]

    # ------------------------------------------------------------------ io
    def save(self, path: str | Path, *, meta: dict | None = None) -> Path:
        """Write a weights-only checkpoint (see the module docstring)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu().clone() for k, v in self.model.state_dict().items()}
        ckpt = {
            "format": FORMAT,
            "model_config": self.cfg.to_dict(),
            "members": len(self.model.members),
            "state_dict": state,
            "calibration": None if self.calibration is None else self.calibration.to_dict(),
            "meta": {**self.meta, **(meta or {})},
        }
        torch.save(ckpt, path)
        return path

    @classmethod
    def load(cls, path: str | Path, *, device: str | None = "cpu", strict: bool = False):
        """Read a checkpoint written by :meth:`save` (``torch.load(weights_only=True)``)."""
        path = Path(path)
        if not path.is_file():
            raise ModelFileError(f"{path}: forecaster checkpoint not found")
        try:
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - any unpickling/format failure
            raise ModelFileError(f"{path}: not a readable weights-only checkpoint: {exc}") from exc
        if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
            raise ModelFileError(f"{path}: not an hrc-ompl forecaster checkpoint ({FORMAT})")
        try:
            cfg = ModelConfig(**ckpt["model_config"])
            model = Ensemble(cfg, members=int(ckpt["members"]))
            model.load_state_dict(ckpt["state_dict"])
            cal = ckpt.get("calibration")
            cal = None if cal is None else Calibration.from_dict(cal)
        except (KeyError, TypeError, RuntimeError, InputError) as exc:
            raise ModelFileError(f"{path}: checkpoint does not match the model: {exc}") from exc
        return cls(model, calibration=cal, strict=strict, device=device,
                   meta=ckpt.get("meta") or {})  # fmt: skip


N_SPREAD_FEATURES = 4


def _spread_features(hs: NDArray, mean: NDArray, sigma: NDArray, cv: NDArray, zv: NDArray):
    """``(N, H, 15, 4)`` per-joint features (metres): network sigma, |mean - CV|,
    |CV - ZV| (speed), and the RMS frame-to-frame acceleration of the last second."""
    acc = hs[:, -10:] - 2.0 * hs[:, -11:-1] + hs[:, -12:-2]  # (N, 10, 15, 3)
    acc = np.sqrt(np.mean(np.sum(acc**2, axis=-1), axis=1))  # (N, 15)
    acc = np.broadcast_to(acc[:, None], sigma.shape)
    feats = [sigma, np.linalg.norm(mean - cv, axis=-1), np.linalg.norm(cv - zv, axis=-1), acc]
    return np.stack(feats, axis=-1)


def _balanced_quantile(sorted_ratios: list[NDArray], coverage: float) -> float:
    """Scale c with mean_d P(r_d <= c) = coverage (bisection on sorted ratio arrays)."""
    lo = 0.0
    hi = max(float(r[-1]) for r in sorted_ratios) + 1e-9
    for _ in range(50):
        c = 0.5 * (lo + hi)
        cov = np.mean([np.searchsorted(r, c, side="right") / len(r) for r in sorted_ratios])
        lo, hi = (c, hi) if cov < coverage else (lo, c)
    return hi


def spread_from_features(cal: Calibration, feats: NDArray) -> NDArray:
    """``spread^2 = sum_i w[h, i]^2 feats[..., i]^2`` -> ``(N, H, 15)``."""
    w = np.asarray(cal.spread_weights)[None, :, None, :]
    return np.sqrt(np.sum((w * feats) ** 2, axis=-1) + 1e-8)


def fit_calibration(
    predictor: CnnBiLstmPredictor, domains: dict, *, coverage: float = TARGET_COVERAGE_2SIGMA,
    fit_blend: bool = True, batch: int = 1024, max_samples: int = 20000,
    grid: tuple[float, ...] = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0),
) -> Calibration:  # fmt: skip
    """Fit the blend and the spread model on validation windows.

    domains: ``{name: WindowSet}`` (e.g. procedural and real validation
    clips); every domain weighs the same. ``blend[h]`` minimises the summed
    per-domain MSE (each normalised by the network's own). The spread uses one
    mix of the features for all steps, searched on a grid (each feature
    scaled by its median), with a per-step scale so the mean over domains of
    the 2-sigma coverage is ``coverage``; the mix whose domains agree best
    (worst-domain gap, in 0.5 % bins) wins, ties to the sharper spread.
    """
    from hrc_ompl.forecast.base import impute_history

    if not 0.0 < coverage < 1.0:
        raise InputError(f"coverage must be in (0, 1), got {coverage}")
    if not domains:
        raise InputError("domains must hold at least one validation window set")
    H = predictor.horizon
    data = []
    for ws in domains.values():
        hs = ws.histories
        if not ws.masks.all():
            hs = np.stack([impute_history(h, m) for h, m in zip(hs, ws.masks, strict=True)])
        parts = [predictor.network(hs[s : s + batch]) for s in range(0, len(hs), batch)]
        mean = np.concatenate([p[0] for p in parts])
        sigma = np.concatenate([p[1] for p in parts])
        cv, zv = _baselines(hs, H)
        data.append((hs, ws.futures, mean, sigma, cv, zv))
    blend = np.ones(H)
    if fit_blend:
        alphas = np.linspace(0.0, 1.0, 21)
        for h in range(H):
            cost = np.zeros_like(alphas)
            for _, fut, mean, _, cv, _ in data:
                ref = np.mean(np.sum((mean[:, h] - fut[:, h]) ** 2, -1))
                for g, a in enumerate(alphas):
                    b = a * mean[:, h] + (1 - a) * cv[:, h]
                    cost[g] += np.mean(np.sum((b - fut[:, h]) ** 2, -1)) / max(ref, 1e-12)
            blend[h] = alphas[int(np.argmin(cost))]
    nf = N_SPREAD_FEATURES
    tmp = Calibration(tuple(blend), tuple((1.0,) + (0.0,) * (nf - 1) for _ in range(H)))
    feats, errs = [], []
    for hs, fut, _, _, _, _ in data:
        predictor.calibration, saved = tmp, predictor.calibration
        try:
            parts = [
                predictor.predict_with_spread(hs[s : s + batch]) for s in range(0, len(hs), batch)
            ]
        finally:
            predictor.calibration = saved
        mean = np.concatenate([p[0] for p in parts])
        sigma = np.concatenate([p[1] for p in parts])
        cv, zv = _baselines(hs, H)
        feats.append(_spread_features(hs, mean, sigma, cv, zv))
        errs.append(np.linalg.norm(mean - fut, axis=-1))
    rng = np.random.default_rng(0)
    combos = [np.array(c, dtype=float) for c in itertools.product((0.0, 1.0), *[grid] * (nf - 1))]
    combos = [c for c in combos if c.any()]
    per_step = []
    for h in range(H):
        F, E = [], []
        for f, e in zip(feats, errs, strict=True):
            f, e = f[:, h].reshape(-1, nf), e[:, h].reshape(-1)
            if len(e) > max_samples:  # a fixed random subset keeps the search fast
                keep = rng.choice(len(e), max_samples, replace=False)
                f, e = f[keep], e[keep]
            F.append(f)
            E.append(e)
        per_step.append((F, E))
    # one feature mix for every step (fewer free parameters, steadier on new data);
    # features scaled by their pooled median so the grid is scale-free
    scale = np.maximum(np.median(np.concatenate(per_step[H // 2][0]), axis=0), 1e-6)
    # per step the scale that makes the mean over domains of the 2-sigma coverage
    # ``coverage``; the mix whose domains agree best (mean worst-domain gap, in
    # 0.5 % bins) wins, ties to the sharper spread (relative to each domain's error)
    best = None
    for comb in combos:
        w = comb / scale
        gaps, size, scales = 0.0, 0.0, []
        for F, E in per_step:
            sp = [np.sqrt((f * w) ** 2 @ np.ones(nf) + 1e-12) for f in F]
            r = [np.sort(e / (2.0 * s)) for e, s in zip(E, sp, strict=True)]
            c = _balanced_quantile(r, coverage)
            covs = [np.searchsorted(ri, c, side="right") / len(ri) for ri in r]
            gaps += max(abs(cv - coverage) for cv in covs) / H
            size += sum(c * float(np.median(s)) / max(float(np.median(e)), 1e-9)
                        for e, s in zip(E, sp, strict=True))  # fmt: skip
            scales.append(c)
        key = (int(gaps / 0.005), size)
        if best is None or key < best[0]:
            best = (key, w, scales)
    weights = np.array([c * best[1] for c in best[2]])
    return Calibration(tuple(blend), tuple(tuple(r) for r in weights))


def default_model_path() -> Path:
    """Path of the shipped checkpoint (package data ``hrc_ompl/forecast/models/default.pt``)."""
    return Path(str(resources.files("hrc_ompl.forecast") / "models" / "default.pt"))


def load_default_predictor(
    *, device: str | None = "cpu", strict: bool = False
) -> CnnBiLstmPredictor:
    """The shipped CNN-BiLSTM ensemble (trained by ``hrc-ompl train``; see its module docstring)."""
    path = default_model_path()
    if not path.is_file():
        raise ModelFileError(
            f"{path}: the default forecaster is missing; rebuild it with "
            "`hrc-ompl train --out hrc_ompl/forecast/models/default.pt`"
        )
    return CnnBiLstmPredictor.load(path, device=device, strict=strict)
