"""Per-joint temporal filters for the 10 Hz skeleton stream, and their lag.

Two filters with the same interface (``update(t, joints, mask) -> (joints,
mask, spread)``, ``reset()``), vectorised over the 15 joints:

- :class:`KalmanJointFilter` (default): a constant-velocity Kalman filter
  per joint (the three axes share one 2x2 covariance), white-noise
  acceleration process model, gating of implausible jumps, coasting through
  short dropouts (off by default: a missing joint stays missing), track
  reset after long ones. Its output is the *posterior at the frame time*, so
  it adds no delay by construction, and a constant-velocity model has no
  steady-state lag on a constant-velocity motion; accelerations show up as
  a small transient lag (:func:`measure_lag`).
- :class:`OneEuroJointFilter`: the One-Euro filter (Casiez, Roussel and
  Vogel, CHI 2012), an adaptive low-pass whose cutoff rises with speed.

Neither ever turns a missing joint into a made-up one unless coasting is
asked for, and then it says so with a growing ``spread``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrc_ompl._checks import require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.human import N_JOINTS
from hrc_ompl.perception._kernels import kalman_kernel

__all__ = [
    "JointFilter",
    "KalmanFilterConfig",
    "KalmanJointFilter",
    "LagResult",
    "OneEuroFilterConfig",
    "OneEuroJointFilter",
    "make_filter",
    "measure_lag",
]

logger = logging.getLogger(__name__)


class JointFilter(Protocol):
    """A stateful per-joint filter of a timestamped skeleton stream."""

    def update(
        self, t: float, joints: NDArray, mask: NDArray
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
        """Filter one frame: ``(15, 3)`` m, ``(15,)`` bool -> (joints, mask, spread (15,) m)."""
        ...

    def reset(self) -> None:
        """Forget all tracks."""
        ...


def _check_frame(t: float, joints: ArrayLike, mask: ArrayLike) -> tuple[float, NDArray, NDArray]:
    tt = float(t)
    if not math.isfinite(tt):
        raise InputError(f"t must be finite (s), got {t!r}")
    z = np.asarray(joints, dtype=np.float64)
    if z.shape != (N_JOINTS, 3):
        raise InputError(f"joints must have shape ({N_JOINTS}, 3), got {z.shape}")
    m = np.asarray(mask, dtype=bool)
    if m.shape != (N_JOINTS,):
        raise InputError(f"mask must have shape ({N_JOINTS},), got {m.shape}")
    return tt, z, m & np.isfinite(z).all(axis=1)


@dataclass(frozen=True)
class KalmanFilterConfig:
    """Settings of :class:`KalmanJointFilter`.

    Attributes
    ----------
    measurement_noise_m : float
        Standard deviation of a lifted joint, per axis (m).
    accel_noise_mps2 : float
        Standard deviation of the (piecewise-constant) joint acceleration
        per step (m/s^2): larger follows faster motion, smooths less.
    initial_speed_mps : float
        Prior standard deviation of a new track's velocity (m/s).
    gate_m : float
        A measurement farther than ``gate_m + gate_sigma * innovation std``
        from the prediction is rejected as a jump (m).
    gate_sigma : float
        See ``gate_m``.
    reinit_after : int
        Consecutive rejections after which the track restarts at the
        measurement (the jump was real).
    max_coast_s : float
        Report a predicted (unmeasured) joint for at most this long (s);
        0 reports missing joints as missing.
    reset_after_s : float
        Drop a track unmeasured this long (s); the next measurement starts
        a new one.
    """

    measurement_noise_m: float = 0.015
    accel_noise_mps2: float = 5.0
    initial_speed_mps: float = 1.0
    gate_m: float = 0.4
    gate_sigma: float = 4.0
    reinit_after: int = 3
    max_coast_s: float = 0.0
    reset_after_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("measurement_noise_m", "accel_noise_mps2", "initial_speed_mps", "gate_m"):
            require_positive(getattr(self, name), name)
        require_positive(self.gate_sigma, "gate_sigma", allow_zero=True)
        require_positive(self.max_coast_s, "max_coast_s", allow_zero=True)
        require_positive(self.reset_after_s, "reset_after_s")
        if int(self.reinit_after) != self.reinit_after or self.reinit_after < 1:
            raise InputError(f"reinit_after must be an integer >= 1, got {self.reinit_after!r}")


class KalmanJointFilter:
    """Constant-velocity Kalman filter per joint (see the module docstring).

    Parameters
    ----------
    config : KalmanFilterConfig, optional
    """

    def __init__(self, config: KalmanFilterConfig | None = None) -> None:
        self.config = config or KalmanFilterConfig()
        self.reset()

    def reset(self) -> None:
        """Forget all tracks."""
        n = N_JOINTS
        self._t: float | None = None
        self._x = np.full((n, 3), np.nan)
        self._v = np.zeros((n, 3))
        self._ppp = np.zeros(n)
        self._ppv = np.zeros(n)
        self._pvv = np.zeros(n)
        self._alive = np.zeros(n, dtype=bool)
        self._since = np.zeros(n)
        self._rejects = np.zeros(n, dtype=np.int64)

    def update(
        self, t: float, joints: ArrayLike, mask: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
        """Filter one frame.

        Parameters
        ----------
        t : float
            Frame time (s), strictly increasing.
        joints : (15, 3) array
            Lifted joints (m); masked entries are ignored.
        mask : (15,) bool array

        Returns
        -------
        joints : (15, 3) array
            Filtered positions (m), NaN where not reported.
        mask : (15,) bool array
        spread : (15,) array
            Per-axis standard deviation of the estimate (m), NaN where not
            reported.
        """
        c = self.config
        t, z, m = _check_frame(t, joints, mask)
        if self._t is not None and t <= self._t:
            raise InputError(f"frame times must increase: got t={t!r} after t={self._t!r}")
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        out = np.empty((N_JOINTS, 3))
        report = np.empty(N_JOINTS, dtype=bool)
        spread = np.empty(N_JOINTS)
        rejects_before = self._rejects.copy()
        kalman_kernel(
            dt, z, m, self._x, self._v, self._ppp, self._ppv, self._pvv, self._alive,
            self._since, self._rejects, c.measurement_noise_m**2, c.accel_noise_mps2**2,
            c.initial_speed_mps, c.gate_m, c.gate_sigma, c.reinit_after, c.max_coast_s,
            c.reset_after_s, out, report, spread,
        )  # fmt: skip
        if logger.isEnabledFor(logging.DEBUG) and np.any(self._rejects > rejects_before):
            logger.debug(
                "rejected %d joint jump(s) at t=%.3f",
                int(np.sum(self._rejects > rejects_before)),
                t,
            )
        return out, report, spread


@dataclass(frozen=True)
class OneEuroFilterConfig:
    """Settings of :class:`OneEuroJointFilter` (Casiez et al. 2012).

    Attributes
    ----------
    min_cutoff_hz : float
        Cutoff at rest (Hz): lower smooths jitter more.
    beta : float
        Cutoff increase per m/s of speed (Hz s/m): higher lags less.
    d_cutoff_hz : float
        Cutoff of the speed estimate (Hz).
    reset_after_s : float
        Restart a joint unmeasured this long (s).
    """

    min_cutoff_hz: float = 1.5
    beta: float = 4.0
    d_cutoff_hz: float = 2.0
    reset_after_s: float = 0.5

    def __post_init__(self) -> None:
        require_positive(self.min_cutoff_hz, "min_cutoff_hz")
        require_positive(self.beta, "beta", allow_zero=True)
        require_positive(self.d_cutoff_hz, "d_cutoff_hz")
        require_positive(self.reset_after_s, "reset_after_s")


def _alpha(cutoff: NDArray | float, dt: float) -> NDArray | float:
    tau = 1.0 / (2.0 * math.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


class OneEuroJointFilter:
    """One-Euro filter per joint (speed-adaptive low-pass). Missing stays missing."""

    def __init__(self, config: OneEuroFilterConfig | None = None) -> None:
        self.config = config or OneEuroFilterConfig()
        self.reset()

    def reset(self) -> None:
        """Forget all tracks."""
        self._t: float | None = None
        self._x = np.full((N_JOINTS, 3), np.nan)
        self._dx = np.zeros((N_JOINTS, 3))
        self._last = np.full(N_JOINTS, -np.inf)

    def update(
        self, t: float, joints: ArrayLike, mask: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
        """Filter one frame (same contract as :meth:`KalmanJointFilter.update`).

        ``spread`` is NaN (the One-Euro filter has no uncertainty model).
        """
        c = self.config
        t, z, m = _check_frame(t, joints, mask)
        if self._t is not None and t <= self._t:
            raise InputError(f"frame times must increase: got t={t!r} after t={self._t!r}")
        self._t = t
        dts = t - self._last
        fresh = m & ~(dts <= c.reset_after_s)
        cont = m & ~fresh
        if np.any(cont):
            dt = dts[cont][:, None]
            prev = self._x[cont]
            dx = (z[cont] - prev) / dt
            ad = _alpha(c.d_cutoff_hz, dt)
            edx = ad * dx + (1 - ad) * self._dx[cont]
            speed = np.linalg.norm(edx, axis=1, keepdims=True)
            a = _alpha(c.min_cutoff_hz + c.beta * speed, dt)
            self._x[cont] = a * z[cont] + (1 - a) * prev
            self._dx[cont] = edx
        self._x[fresh] = z[fresh]
        self._dx[fresh] = 0.0
        self._last[m] = t
        out = np.where(m[:, None], self._x, np.nan)
        return out, m.copy(), np.full(N_JOINTS, np.nan)


def make_filter(config: KalmanFilterConfig | OneEuroFilterConfig | None) -> JointFilter | None:
    """The filter for a config (``None`` -> no filtering)."""
    if config is None:
        return None
    if isinstance(config, KalmanFilterConfig):
        return KalmanJointFilter(config)
    if isinstance(config, OneEuroFilterConfig):
        return OneEuroJointFilter(config)
    raise InputError(
        f"filter config must be KalmanFilterConfig, OneEuroFilterConfig or None, got {config!r}"
    )


@dataclass(frozen=True)
class LagResult:
    """What :func:`measure_lag` measured.

    Attributes
    ----------
    lag_s : float
        Delay that best aligns the filtered track with the truth (s):
        ``filtered(t) ~ truth(t - lag_s)``; > 0 means the filter lags.
    rms_error_m : float
        RMS position error of the filtered track against the truth (m).
    raw_rms_error_m : float
        RMS error of the unfiltered measurements (m).
    """

    lag_s: float
    rms_error_m: float
    raw_rms_error_m: float


def measure_lag(
    make: Callable[[], JointFilter],
    *,
    motion: str = "sine",
    rate_hz: float = 10.0,
    duration_s: float = 20.0,
    speed_mps: float = 1.0,
    amplitude_m: float = 0.3,
    frequency_hz: float = 0.5,
    noise_m: float = 0.0,
    warmup_s: float = 2.0,
    seed: int = 0,
) -> LagResult:
    """Added lag of a joint filter on a known track, sampled at ``rate_hz``.

    Every joint follows the same 1-D track along world X: ``"ramp"`` (constant
    velocity ``speed_mps``) or ``"sine"`` (``amplitude_m``, ``frequency_hz``,
    peak speed ``2 pi A f``), with optional Gaussian measurement noise
    (``noise_m`` per axis, ``seed``). The lag is the shift ``tau`` in
    [-0.5, 0.5] s minimising ``sum |filtered(t) - truth(t - tau)|^2`` after
    ``warmup_s`` (1 ms grid, analytic truth).
    """
    if motion not in ("ramp", "sine"):
        raise InputError(f"motion must be 'ramp' or 'sine', got {motion!r}")
    rate = require_positive(rate_hz, "rate_hz")
    t = np.arange(int(round(duration_s * rate))) / rate
    w = 2 * math.pi * frequency_hz

    def truth(tt: NDArray) -> NDArray:
        return speed_mps * tt if motion == "ramp" else amplitude_m * np.sin(w * tt)

    rng = np.random.default_rng(seed)
    base = np.linspace(-0.5, 0.5, N_JOINTS)
    filt = make()
    est = np.empty((t.size, N_JOINTS))
    raw = np.empty((t.size, N_JOINTS))
    mask = np.ones(N_JOINTS, dtype=bool)
    for k, tk in enumerate(t):
        z = np.zeros((N_JOINTS, 3))
        z[:, 0] = truth(np.array(tk)) + base
        z[:, 2] = 1.0
        z = z + noise_m * rng.standard_normal(z.shape)
        raw[k] = z[:, 0] - base
        out, _, _ = filt.update(float(tk), z, mask)
        est[k] = out[:, 0] - base
    keep = t >= warmup_s
    tk, ek = t[keep], est[keep]
    taus = np.linspace(-0.5, 0.5, 1001)
    cost = [np.mean((ek - truth(tk - tau)[:, None]) ** 2) for tau in taus]
    tau = float(taus[int(np.argmin(cost))])
    rms = float(np.sqrt(np.mean((ek - truth(tk)[:, None]) ** 2)))
    raw_rms = float(np.sqrt(np.mean((raw[keep] - truth(tk)[:, None]) ** 2)))
    return LagResult(lag_s=tau, rms_error_m=rms, raw_rms_error_m=raw_rms)
