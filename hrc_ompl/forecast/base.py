"""Forecast types, the predictor interface, history imputation and the baselines.

This module is torch-free: the planner, the risk field and the digital twin
import it without pulling in torch. The neural predictors live in
:mod:`hrc_ompl.forecast.neural` (torch) and are reached through
:func:`hrc_ompl.forecast.load_default_predictor`.

Conventions
-----------
- A history is ``(T, 15, 3)`` metres in the world frame (Z up) sampled at
  10 Hz, oldest frame first; the last frame is "now".
- A forecast is ``(H, 15, 3)``: the poses at ``now + k * dt_s`` for
  ``k = 1..H`` (paper: H = 10, dt = 0.1 s, i.e. one second).
- Missing joints are NaN in the history plus ``mask`` False. Every predictor
  imputes them (:func:`impute_history`) before predicting, so its output never
  contains NaN.
- ``spread`` is a per-joint radial 1-sigma scale in metres: the ``k``-sigma
  ball around ``mean[h, j]`` (radius ``k * spread[h, j]``) is the region the
  calibration report checks (``eval-forecast``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.human import JOINT_INDEX, N_JOINTS, ROOT, check_skeleton

log = logging.getLogger(__name__)

#: Paper operating point: 30 frames (3 s) of history, 10 frames (1 s) of forecast, 10 Hz.
HISTORY_FRAMES = 30
HORIZON = 10
DT_S = 0.1

_LEFT_RIGHT = [
    ("LSHO", "RSHO"), ("LAEL", "RAEL"), ("LWPS", "RWPS"),
    ("LHIP", "RHIP"), ("LKNE", "RKNE"), ("LHEE", "RHEE"),
]  # fmt: skip
#: ``MIRROR[j]`` is the joint on the other side of the body (itself for midline joints).
MIRROR: NDArray[np.int64] = np.arange(N_JOINTS)
for _a, _b in _LEFT_RIGHT:
    MIRROR[JOINT_INDEX[_a]], MIRROR[JOINT_INDEX[_b]] = JOINT_INDEX[_b], JOINT_INDEX[_a]


@dataclass(frozen=True)
class Forecast:
    """A skeleton forecast.

    Attributes
    ----------
    mean : (H, 15, 3) float64
        Predicted joint positions, metres, world frame, at ``now + k*dt_s``, k = 1..H.
    spread : (H, 15) float64 or None
        Per-joint radial 1-sigma scale (metres); None for point forecasts.
    dt_s : float
        Step between forecast frames (0.1 s at 10 Hz).
    """

    mean: NDArray[np.float64]
    spread: NDArray[np.float64] | None = None
    dt_s: float = DT_S
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        mean = check_skeleton(self.mean, "mean")
        if mean.ndim != 3:
            raise InputError(f"mean must have shape (H, 15, 3), got {mean.shape}")
        if not np.all(np.isfinite(mean)):
            raise InputError("mean contains NaN/inf")
        object.__setattr__(self, "mean", mean)
        if self.spread is not None:
            spread = np.asarray(self.spread, dtype=np.float64)
            if spread.shape != mean.shape[:2]:
                raise InputError(f"spread must have shape {mean.shape[:2]}, got {spread.shape}")
            if not np.all(np.isfinite(spread)) or np.any(spread < 0):
                raise InputError("spread must be finite and >= 0")
            object.__setattr__(self, "spread", spread)
        if not np.isfinite(self.dt_s) or self.dt_s <= 0:
            raise InputError(f"dt_s must be > 0, got {self.dt_s!r}")

    @property
    def horizon(self) -> int:
        """Number of forecast frames H."""
        return self.mean.shape[0]

    @property
    def times_s(self) -> NDArray[np.float64]:
        """``(H,)`` seconds after "now" of each forecast frame."""
        return self.dt_s * np.arange(1, self.horizon + 1)

    def with_current(self, pose: NDArray) -> NDArray[np.float64]:
        """Stack the current pose in front of the forecast: ``(H+1, 15, 3)`` for the risk field.

        NaN joints of ``pose`` (occluded now) are replaced by the first forecast frame.
        """
        p = check_skeleton(pose, "pose")
        if p.shape != (N_JOINTS, 3):
            raise InputError(f"pose must have shape (15, 3), got {p.shape}")
        p = np.where(np.isfinite(p), p, self.mean[0])
        return np.concatenate([p[None], self.mean], axis=0)

    def spread_with_current(self, current: float = 0.0) -> NDArray[np.float64] | None:
        """``(H+1, 15)`` spread with ``current`` (metres) for the observed frame, or None."""
        if self.spread is None:
            return None
        return np.concatenate([np.full((1, N_JOINTS), float(current)), self.spread], axis=0)


@runtime_checkable
class Predictor(Protocol):
    """Anything that turns a skeleton history into a :class:`Forecast`."""

    name: str
    horizon: int

    def predict(self, history: NDArray, mask: NDArray | None = None) -> Forecast:
        """history ``(T, 15, 3)``, mask ``(T, 15)`` bool (True = observed) -> Forecast."""
        ...

    def predict_batch(self, histories: NDArray, masks: NDArray | None = None) -> list[Forecast]:
        """histories ``(N, T, 15, 3)``, masks ``(N, T, 15)`` -> N forecasts."""
        ...


def check_history(
    history: NDArray, mask: NDArray | None = None, name: str = "history"
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Validate a history and return it with its mask (NaN joints are unobserved).

    history: ``(T, 15, 3)``; mask: ``(T, 15)`` bool or None. Returns
    ``(history, mask)`` where ``mask`` is False wherever the caller said so or
    any coordinate is non-finite.
    """
    h = check_skeleton(history, name)
    if h.ndim != 3 or h.shape[0] < 1:
        raise InputError(f"{name} must have shape (T, 15, 3) with T >= 1, got {h.shape}")
    finite = np.all(np.isfinite(h), axis=-1)
    if mask is None:
        m = finite
    else:
        m = np.asarray(mask, dtype=bool)
        if m.shape != h.shape[:2]:
            raise InputError(f"mask must have shape {h.shape[:2]}, got {m.shape}")
        m = m & finite
    return h, m


def impute_history(history: NDArray, mask: NDArray | None = None) -> NDArray[np.float64]:
    """Fill unobserved joints of a history; the result is finite everywhere.

    Policy, per joint:

    1. gaps between observed frames: linear interpolation in time;
    2. before the first / after the last observation: the joint keeps its
       offset from the root (L3) at the nearest observed frame (it is carried
       along with the body), or is held where the root is unknown too;
    3. never observed: the mirror joint reflected through the body midline
       (L3-C7-CLAV plane) if that one is seen, else placed at the root.

    history: ``(T, 15, 3)`` metres; mask ``(T, 15)`` bool (True = observed).
    Returns ``(T, 15, 3)``. Raises :class:`InputError` when no joint is
    observed in any frame (there is no person to forecast).
    """
    h, m = check_history(history, mask)
    if m.all():
        return h.copy()
    if not m.any():
        raise InputError("history has no observed joint in any frame; cannot forecast")
    out = np.where(m[..., None], h, np.nan)
    t = np.arange(h.shape[0], dtype=np.float64)
    # The root first: it anchors the carry rule for every other joint.
    order = [ROOT] + [j for j in range(N_JOINTS) if j != ROOT]
    seen = m.any(axis=0)
    if not seen[ROOT]:
        out[:, ROOT] = _root_from_others(out)
        if np.all(np.isfinite(out[:, ROOT])):
            seen = seen.copy()
            seen[ROOT] = True
    for j in order:
        obs = m[:, j]
        if not obs.any():
            continue
        idx = np.flatnonzero(obs)
        for a in range(3):
            out[idx[0] : idx[-1] + 1, j, a] = np.interp(
                t[idx[0] : idx[-1] + 1], t[idx], h[idx, j, a]
            )
        root_ok = np.all(np.isfinite(out[:, ROOT]), axis=-1) if j != ROOT else None
        for lo, hi, ref in ((0, idx[0], idx[0]), (idx[-1] + 1, h.shape[0], idx[-1])):
            if lo >= hi:
                continue
            if j != ROOT and root_ok is not None and root_ok[ref] and np.all(root_ok[lo:hi]):
                out[lo:hi, j] = out[lo:hi, ROOT] + (out[ref, j] - out[ref, ROOT])
            else:
                out[lo:hi, j] = out[ref, j]
    # Never-observed joints: mirror, else the root.
    for j in np.flatnonzero(~m.any(axis=0)):
        if j == ROOT:
            continue
        k = MIRROR[j]
        if k != j and m[:, k].any():
            out[:, j] = _reflect_midline(out, out[:, k])
        if not np.all(np.isfinite(out[:, j])):
            out[:, j] = out[:, ROOT]
    if not np.all(np.isfinite(out)):
        # Only reachable when the root itself could not be placed: hold any seen joint.
        anchor = np.nanmean(out, axis=1)
        anchor = np.where(np.isfinite(anchor), anchor, np.nanmean(anchor, axis=0))
        out = np.where(np.isfinite(out), out, anchor[:, None, :])
    return out


def _root_from_others(p: NDArray) -> NDArray:
    """L3 estimate ``(T, 3)`` from the hip midpoint and C7 (NaN where they are missing)."""
    hips = 0.5 * (p[:, JOINT_INDEX["LHIP"]] + p[:, JOINT_INDEX["RHIP"]])
    return hips + 0.23 * (p[:, JOINT_INDEX["C7"]] - hips)


def _reflect_midline(p: NDArray, q: NDArray) -> NDArray:
    """Reflect points ``q (T, 3)`` through the sagittal plane of skeleton frames ``p (T, 15, 3)``.

    The plane holds L3 and the vertical; its normal is the horizontal shoulder
    or hip line of whatever pair is observed. Falls back to ``q`` itself.
    """
    root = p[:, ROOT]
    lat = None
    for a, b in (("LSHO", "RSHO"), ("LHIP", "RHIP"), ("LAEL", "RAEL"), ("LKNE", "RKNE")):
        d = p[:, JOINT_INDEX[a]] - p[:, JOINT_INDEX[b]]
        if np.all(np.isfinite(d)):
            lat = d
            break
    if lat is None:
        return q.copy()
    lat = lat.copy()
    lat[:, 2] = 0.0
    n = np.linalg.norm(lat, axis=-1, keepdims=True)
    if np.any(n < 1e-6):
        return q.copy()
    lat /= n
    s = np.sum((q - root) * lat, axis=-1, keepdims=True)
    return q - 2.0 * s * lat


class _PredictorBase:
    """Shared validation, imputation and batching for the predictors in this package."""

    name = "base"
    horizon = HORIZON
    dt_s = DT_S
    #: frames the method needs at least
    min_history = 1

    def _prepare(self, history: NDArray, mask: NDArray | None) -> NDArray[np.float64]:
        h, m = check_history(history, mask)
        return impute_history(h, m)

    def predict(self, history: NDArray, mask: NDArray | None = None) -> Forecast:
        """Forecast the next ``horizon`` frames.

        history: ``(T, 15, 3)`` metres, world frame, 10 Hz, last frame = now;
        mask: ``(T, 15)`` bool (True = observed) or None (NaN = unobserved).
        Returns a :class:`Forecast` with ``mean (H, 15, 3)``.
        """
        h = self._prepare(history, mask)
        return self._predict_clean(h)

    def predict_batch(self, histories: NDArray, masks: NDArray | None = None) -> list[Forecast]:
        """histories ``(N, T, 15, 3)``, masks ``(N, T, 15)`` or None -> list of N forecasts."""
        hs = check_skeleton(histories, "histories")
        if hs.ndim != 4:
            raise InputError(f"histories must have shape (N, T, 15, 3), got {hs.shape}")
        if masks is not None:
            masks = np.asarray(masks, dtype=bool)
            if masks.shape != hs.shape[:3]:
                raise InputError(f"masks must have shape {hs.shape[:3]}, got {masks.shape}")
        clean = (
            np.stack(
                [self._prepare(hs[i], None if masks is None else masks[i]) for i in range(len(hs))]
            )
            if len(hs)
            else np.empty((0, *hs.shape[1:]))
        )
        return self._predict_clean_batch(clean)

    def _predict_clean(self, h: NDArray) -> Forecast:
        return self._predict_clean_batch(h[None])[0]

    def _predict_clean_batch(self, hs: NDArray) -> list[Forecast]:
        means = self.predict_array(hs)
        return [Forecast(mean=m, dt_s=self.dt_s, source=self.name) for m in means]

    def predict_array(self, hs: NDArray) -> NDArray[np.float64]:
        """Vectorised core on clean (imputed) histories: ``(N, T, 15, 3)`` -> ``(N, H, 15, 3)``."""
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(horizon={self.horizon})"


class ZeroVelocityPredictor(_PredictorBase):
    """Every future frame equals the last observed pose."""

    name = "zero_velocity"

    def __init__(self, horizon: int = HORIZON) -> None:
        self.horizon = _check_horizon(horizon)

    def predict_array(self, hs: NDArray) -> NDArray[np.float64]:
        return np.repeat(hs[:, -1:], self.horizon, axis=1)


class ConstantVelocityPredictor(_PredictorBase):
    """Each joint keeps the velocity of its last frame-to-frame displacement.

    ``p(now + k) = p(now) + k * (p(now) - p(now - 1))``: exact for a person
    moving at constant velocity. With one frame it degrades to zero velocity.
    """

    name = "constant_velocity"
    min_history = 2

    def __init__(self, horizon: int = HORIZON) -> None:
        self.horizon = _check_horizon(horizon)

    def predict_array(self, hs: NDArray) -> NDArray[np.float64]:
        last = hs[:, -1]
        v = hs[:, -1] - hs[:, -2] if hs.shape[1] >= 2 else np.zeros_like(last)
        k = np.arange(1, self.horizon + 1, dtype=np.float64)[None, :, None, None]
        return last[:, None] + k * v[:, None]


class ConstantAccelerationPredictor(_PredictorBase):
    """Second-order extrapolation from the last three frames (exact for constant acceleration)."""

    name = "constant_acceleration"
    min_history = 3

    def __init__(self, horizon: int = HORIZON) -> None:
        self.horizon = _check_horizon(horizon)

    def predict_array(self, hs: NDArray) -> NDArray[np.float64]:
        if hs.shape[1] < 3:
            return ConstantVelocityPredictor(self.horizon).predict_array(hs)
        p0, p1, p2 = hs[:, -1], hs[:, -2], hs[:, -3]
        a = p0 - 2.0 * p1 + p2
        v = p0 - p1 + 0.5 * a
        k = np.arange(1, self.horizon + 1, dtype=np.float64)[None, :, None, None]
        return p0[:, None] + k * v[:, None] + 0.5 * k**2 * a[:, None]


def _check_horizon(horizon: int) -> int:
    if int(horizon) != horizon or horizon < 1:
        raise InputError(f"horizon must be a positive integer, got {horizon!r}")
    return int(horizon)


def baseline_predictors(horizon: int = HORIZON) -> dict[str, _PredictorBase]:
    """The three baselines keyed by name (zero, constant velocity, constant acceleration)."""
    preds = (
        ZeroVelocityPredictor(horizon),
        ConstantVelocityPredictor(horizon),
        ConstantAccelerationPredictor(horizon),
    )
    return {p.name: p for p in preds}


class EnsemblePredictor(_PredictorBase):
    """Combine several predictors: mean of their forecasts, spread from their disagreement.

    ``spread[h, j] = temperature * sqrt(mean_k |mean_k - mean|^2 / 3 + mean_k spread_k^2)``
    (member spreads count where they have one). Works with any
    :class:`Predictor`; the CNN-BiLSTM ensemble has a faster built-in path.
    """

    name = "ensemble"

    def __init__(self, members: list, *, temperature: float = 1.0, name: str = "ensemble") -> None:
        if not members:
            raise InputError("members must be a non-empty list of predictors")
        hs = {m.horizon for m in members}
        if len(hs) != 1:
            raise InputError(f"members must share one horizon, got {sorted(hs)}")
        self.members = list(members)
        self.horizon = hs.pop()
        self.temperature = float(temperature)
        if not np.isfinite(self.temperature) or self.temperature <= 0:
            raise InputError(f"temperature must be > 0, got {temperature!r}")
        self.name = name

    def predict(self, history: NDArray, mask: NDArray | None = None) -> Forecast:
        return self._combine([m.predict(history, mask) for m in self.members])

    def predict_batch(self, histories: NDArray, masks: NDArray | None = None) -> list[Forecast]:
        per = [m.predict_batch(histories, masks) for m in self.members]
        return [self._combine([p[i] for p in per]) for i in range(len(per[0]))]

    def _combine(self, fs: list[Forecast]) -> Forecast:
        means = np.stack([f.mean for f in fs])
        mean = means.mean(axis=0)
        var = np.sum((means - mean) ** 2, axis=-1).mean(axis=0) / 3.0
        own = [f.spread**2 for f in fs if f.spread is not None]
        if own:
            var = var + np.mean(own, axis=0)
        return Forecast(mean=mean, spread=self.temperature * np.sqrt(var), source=self.name)
