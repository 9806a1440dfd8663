"""The compared methods as configuration: one dict of :class:`~.config.MonitorConfig` switches each.

=====================  ==========================================================
``ours``               CNN-BiLSTM forecast (mean) + capsule APF + A-RRT*
``ours_spread``        the same with the forecast's spread inflating the capsules
``ours_ssm``           ours with the ISO/TS 15066 SSM layer under the APF enforced
                       (protective stop when the separation margin goes negative)
``constant_velocity``  constant-velocity forecast + APF + A-RRT*
``no_prediction``      risk of the current pose only (reactive, kinematic-only)
``static_person``      plan once around the person's initial pose; no rescoring
``rrtconnect``         OMPL's RRTConnect in place of A-RRT* (same checker/objective)
``ssm``                plain ISO/TS 15066 speed and separation monitoring:
                       protective stop on a negative margin, no replanning
=====================  ==========================================================

>>> cfg = method_config("no_prediction", tau=25.0)   # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from hrc_ompl.errors import InputError
from hrc_ompl.execution.config import MonitorConfig

__all__ = ["METHODS", "method_config"]

#: Method name -> the MonitorConfig fields it sets.
METHODS: dict[str, dict[str, Any]] = {
    "ours": {
        "predictor": "default",
        "use_prediction": True,
        "use_spread": False,
        "rescore": True,
        "replan": True,
        "planner": "arrtstar",
        "ssm_enforce": False,
        "nominal_around_person": False,
    },
    "constant_velocity": {
        "predictor": "constant_velocity",
        "use_prediction": True,
        "rescore": True,
        "replan": True,
        "planner": "arrtstar",
        "ssm_enforce": False,
        "nominal_around_person": False,
    },
    "no_prediction": {
        "use_prediction": False,
        "rescore": True,
        "replan": True,
        "planner": "arrtstar",
        "ssm_enforce": False,
        "nominal_around_person": False,
    },
    "static_person": {
        "rescore": False,
        "replan": False,
        "ssm_enforce": False,
        "nominal_around_person": True,
        "planner": "arrtstar",
    },
    "rrtconnect": {
        "predictor": "default",
        "use_prediction": True,
        "use_spread": False,
        "rescore": True,
        "replan": True,
        "planner": "rrtconnect",
        "ssm_enforce": False,
        "nominal_around_person": False,
    },
    "ours_spread": {
        "predictor": "default",
        "use_prediction": True,
        "use_spread": True,
        "rescore": True,
        "replan": True,
        "planner": "arrtstar",
        "ssm_enforce": False,
        "nominal_around_person": False,
    },
    "ssm": {"rescore": False, "replan": False, "ssm_enforce": True, "nominal_around_person": False},
}
METHODS["ours_ssm"] = {**METHODS["ours"], "ssm_enforce": True}


def method_config(name: str, base: MonitorConfig | None = None, **overrides: Any) -> MonitorConfig:
    """The :class:`MonitorConfig` of method ``name``: ``base`` (default settings) with the
    method's switches, then ``overrides`` (e.g. ``tau``, ``latency``, ``seed``)."""
    if name not in METHODS:
        raise InputError(f"method must be one of {sorted(METHODS)}, got {name!r}")
    cfg = replace(base or MonitorConfig(), **METHODS[name])
    return replace(cfg, **overrides) if overrides else cfg
