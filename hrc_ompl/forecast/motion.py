"""A motion clip: a 15-joint skeleton sequence at a fixed rate, plus resampling.

Both motion sources (:mod:`hrc_ompl.forecast.bvh` for recorded clips,
:mod:`hrc_ompl.forecast.procedural` for generated ones) return
:class:`MotionClip`, which is what windowing, training, evaluation and the
digital twin consume.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from hrc_ompl._checks import require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.human import N_JOINTS, check_skeleton


@dataclass(frozen=True)
class MotionClip:
    """A skeleton sequence.

    Attributes
    ----------
    positions : (T, 15, 3) float64
        Joint positions, metres, world frame (Z up). NaN where unobserved.
    rate_hz : float
        Sampling rate (10 Hz for the forecaster).
    name : str
        Clip identifier (file stem or generator label); splits are by clip name.
    mask : (T, 15) bool or None
        True = observed; None means "all finite joints observed".
    group : str
        Who/what the clip comes from (person, skeleton convention, generator);
        used to hold out whole groups for testing.
    meta : dict
        Free-form provenance (source file, unit, height, ...).
    """

    positions: NDArray[np.float64]
    rate_hz: float
    name: str = "clip"
    mask: NDArray[np.bool_] | None = None
    group: str = ""
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        p = check_skeleton(self.positions, "positions")
        if p.ndim != 3:
            raise InputError(f"positions must have shape (T, 15, 3), got {p.shape}")
        object.__setattr__(self, "positions", p)
        require_positive(self.rate_hz, "rate_hz")
        if self.mask is not None:
            m = np.asarray(self.mask, dtype=bool)
            if m.shape != p.shape[:2]:
                raise InputError(f"mask must have shape {p.shape[:2]}, got {m.shape}")
            object.__setattr__(self, "mask", m)

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def duration_s(self) -> float:
        return (self.n_frames - 1) / self.rate_hz

    @property
    def observed(self) -> NDArray[np.bool_]:
        """``(T, 15)`` True where the joint is observed and finite."""
        fin = np.all(np.isfinite(self.positions), axis=-1)
        return fin if self.mask is None else (fin & self.mask)

    def resampled(self, rate_hz: float, *, speed: float = 1.0, phase_s: float = 0.0) -> MotionClip:
        """Linear resampling to ``rate_hz``; see :func:`resample`."""
        pos = resample(self.positions, self.rate_hz, rate_hz, speed=speed, phase_s=phase_s)
        mask = None
        if self.mask is not None:
            mk = resample(
                self.mask[..., None].astype(float),
                self.rate_hz,
                rate_hz,
                speed=speed,
                phase_s=phase_s,
            )[..., 0]
            mask = mk > 0.999
        return replace(self, positions=pos, rate_hz=float(rate_hz), mask=mask)


def resample(
    x: NDArray, rate_in_hz: float, rate_out_hz: float, *, speed: float = 1.0, phase_s: float = 0.0
) -> NDArray[np.float64]:
    """Resample a sequence ``(T, ...)`` by linear interpolation in time.

    Output frame ``k`` is the input at time ``phase_s + k * speed / rate_out_hz``
    (seconds of the input clip), for every such time inside the clip.
    ``speed > 1`` plays the motion faster (augmentation). NaN propagates from
    either neighbour, so missing joints stay missing.
    """
    require_positive(rate_in_hz, "rate_in_hz")
    require_positive(rate_out_hz, "rate_out_hz")
    require_positive(speed, "speed")
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    if n == 0:
        return x.copy()
    dur = (n - 1) / rate_in_hz
    if phase_s < 0 or phase_s > dur:
        raise InputError(f"phase_s must be within [0, {dur:.3f}] s, got {phase_s}")
    n_out = int(np.floor((dur - phase_s) * rate_out_hz / speed + 1e-9)) + 1
    t = (phase_s + np.arange(n_out) * speed / rate_out_hz) * rate_in_hz
    i0 = np.clip(np.floor(t).astype(np.int64), 0, n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    w = (t - i0).reshape((-1,) + (1,) * (x.ndim - 1))
    return (1.0 - w) * x[i0] + w * x[i1]


def stack_observed(clip: MotionClip) -> tuple[NDArray, NDArray]:
    """``(positions with NaN where unobserved, mask)`` of a clip."""
    obs = clip.observed
    pos = np.where(obs[..., None], clip.positions, np.nan)
    return pos, obs


__all__ = ["MotionClip", "N_JOINTS", "resample", "stack_observed"]
