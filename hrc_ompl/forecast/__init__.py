"""Human-motion forecasting: 30 frames (3 s) of skeleton history -> 10 frames (1 s) ahead.

Torch-free at import: the types, baselines, BVH loader and procedural motion
source load without torch; the CNN-BiLSTM (:mod:`hrc_ompl.forecast.neural`)
is imported only by :func:`load_default_predictor` or explicitly.

>>> from hrc_ompl.forecast import ConstantVelocityPredictor, load_default_predictor
>>> f = load_default_predictor().predict(history)        # history (30, 15, 3)  # doctest: +SKIP
>>> f.mean.shape, f.spread.shape                          # (10, 15, 3), (10, 15)  # doctest: +SKIP

The shipped model ``hrc_ompl/forecast/models/default.pt`` is rebuilt with::

    hrc-ompl train --out hrc_ompl/forecast/models/default.pt

(fixed seed 0; procedural clips plus the shared CMU clips listed in
:mod:`hrc_ompl.forecast.data`, with CMU subjects 06 and 01 held out for testing).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hrc_ompl.forecast.base import (
    DT_S,
    HISTORY_FRAMES,
    HORIZON,
    ConstantAccelerationPredictor,
    ConstantVelocityPredictor,
    EnsemblePredictor,
    Forecast,
    Predictor,
    ZeroVelocityPredictor,
    baseline_predictors,
    impute_history,
)
from hrc_ompl.forecast.motion import MotionClip

if TYPE_CHECKING:  # pragma: no cover
    from hrc_ompl.forecast.neural import CnnBiLstmPredictor

__all__ = [
    "DT_S",
    "HISTORY_FRAMES",
    "HORIZON",
    "CnnBiLstmPredictor",
    "ConstantAccelerationPredictor",
    "ConstantVelocityPredictor",
    "EnsemblePredictor",
    "Forecast",
    "MotionClip",
    "Predictor",
    "ZeroVelocityPredictor",
    "baseline_predictors",
    "impute_history",
    "load_default_predictor",
]


def load_default_predictor(*, device: str | None = "cpu", strict: bool = False):
    """The shipped CNN-BiLSTM ensemble with calibrated spread (imports torch)."""
    from hrc_ompl.forecast.neural import load_default_predictor as _load

    return _load(device=device, strict=strict)


def __getattr__(name: str):
    if name == "CnnBiLstmPredictor":
        from hrc_ompl.forecast.neural import CnnBiLstmPredictor

        return CnnBiLstmPredictor
    raise AttributeError(f"module 'hrc_ompl.forecast' has no attribute {name!r}")
