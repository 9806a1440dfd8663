"""Wiring of the real components into the callables the monitor takes.

The monitor (:mod:`.monitor`) depends only on small callables so it can be
tested with stand-ins. This module builds them from the package's parts:

- :func:`resolve_predictor`: a predictor by name (shipped CNN-BiLSTM, with a
  logged fallback to constant velocity when the checkpoint is missing);
- :func:`make_risk_factory`: ``(poses, mask, spread) -> RiskField``;
- :func:`make_planner`: ``(start, goal, field, *, time_limit_s, seed) -> PlanResult``
  through :func:`hrc_ompl.planners.plan_joint_path` (A-RRT* or RRTConnect);
- :func:`make_timing`: TOPP-RA with the robot's limits;
- :func:`make_ssm`: the ISO/TS 15066 margin of the current state.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.execution.config import MonitorConfig
from hrc_ompl.execution.monitor import SsmReading

logger = logging.getLogger(__name__)

__all__ = [
    "make_planner",
    "make_risk_factory",
    "make_ssm",
    "make_timing",
    "resolve_predictor",
]


def resolve_predictor(name: str, horizon: int = 10) -> Any:
    """A predictor by name: ``"default"`` (shipped CNN-BiLSTM), ``"constant_velocity"``,
    ``"constant_acceleration"`` or ``"zero"``.

    ``"default"`` falls back to constant velocity, with a warning, when the
    shipped checkpoint (or torch) is not available.
    """
    from hrc_ompl.forecast.base import (
        ConstantAccelerationPredictor,
        ConstantVelocityPredictor,
        ZeroVelocityPredictor,
    )

    if name == "constant_velocity":
        return ConstantVelocityPredictor(horizon)
    if name == "constant_acceleration":
        return ConstantAccelerationPredictor(horizon)
    if name == "zero":
        return ZeroVelocityPredictor(horizon)
    if name != "default":
        raise InputError(f"unknown predictor {name!r}")
    try:
        from hrc_ompl.forecast import load_default_predictor

        return load_default_predictor()
    except Exception as exc:  # missing checkpoint, missing torch, incompatible file
        logger.warning(
            "shipped forecaster unavailable (%s: %s); falling back to constant velocity",
            type(exc).__name__,
            exc,
        )
        return ConstantVelocityPredictor(horizon)


def make_risk_factory(robot: Any, risk_config: Any = None, human: Any = None) -> Callable:
    """``(poses (H+1,15,3), mask (H+1,15) | None, spread (H+1,15) | None) -> RiskField``."""
    from hrc_ompl.risk import RiskField

    def factory(poses, mask, spread):
        return RiskField(robot, poses, config=risk_config, human=human, mask=mask, spread=spread)

    return factory


def make_timing(
    velocity_limits: NDArray | None = None,
    acceleration_limits: NDArray | None = None,
    config: Any = None,
) -> Callable[[NDArray], Any]:
    """``path (N, 6) -> TimedTrajectory`` (TOPP-RA, rest to rest)."""
    from hrc_ompl.timing import time_parameterize

    def timing(path):
        return time_parameterize(
            path,
            velocity_limits=velocity_limits,
            acceleration_limits=acceleration_limits,
            config=config,
        )

    return timing


#: With fixed latency, planner attempts (of ``max_nodes`` each) per call: the budget
#: that replaces the wall-clock limit.
FIXED_LATENCY_ATTEMPTS = 3
#: With fixed latency, the wall-clock safety cap of one planner call (s).
FIXED_LATENCY_WALL_CAP_S = 30.0


def make_planner(
    config: MonitorConfig, checker: Any, planner_config: Any = None
) -> Callable[..., Any]:
    """``(start, goal, field, *, time_limit_s, seed) -> PlanResult`` via ``plan_joint_path``.

    ``config.planner`` picks A-RRT* or RRTConnect (same checker and objective);
    ``planner_config`` is handed through (None = the planner's defaults). Unless
    it fixes ``tau``, the planner plans against ``release_fraction * tau``, the
    threshold a new trajectory must be under to be committed. With
    ``config.latency.mode == "fixed"`` the search is bounded by
    :data:`FIXED_LATENCY_ATTEMPTS` node budgets instead of ``time_limit_s``
    (bit-reproducible trials).
    """
    name = config.planner
    fixed_tau = None if planner_config is None else planner_config.tau
    # Fixed latency promises trials that are bit-reproducible whatever the machine load,
    # so the search is bounded by a node budget (attempts x max_nodes), not by wall time;
    # the wall limit becomes a generous safety cap that a budgeted search never reaches.
    deterministic = config.latency.mode == "fixed"

    def planner(start, goal, field, *, time_limit_s, seed):
        # Imported on first use: a trial that never replans never loads OMPL.
        from dataclasses import replace

        from hrc_ompl.planners import ARRTstarConfig, plan_joint_path

        cfg = planner_config or ARRTstarConfig()
        if fixed_tau is None:
            # Plan below the monitor's release threshold (the hysteresis band).
            tau = config.tau if config.tau is not None else getattr(field, "tau", 20.0)
            cfg = replace(cfg, tau=config.release_fraction * float(tau))
        if deterministic:
            cfg = replace(cfg, max_attempts=cfg.max_attempts or FIXED_LATENCY_ATTEMPTS)
            time_limit_s = max(float(time_limit_s), FIXED_LATENCY_WALL_CAP_S)
        return plan_joint_path(
            start,
            goal,
            field,
            checker,
            cfg,
            time_limit_s=time_limit_s,
            seed=seed,
            planner=name,
        )

    return planner


def make_ssm(
    robot: Any,
    human: Any = None,
    ssm_config: Any = None,
    acceleration_limits: NDArray | None = None,
) -> Callable[..., SsmReading]:
    """``(q (6,), qd (6,), pose (15,3), person_velocity (15,3)) -> SsmReading``.

    Separation: the minimum signed distance between the robot's link
    capsules and the person's capsules (missing joints filled with their
    uncertainty radius, :func:`hrc_ompl.human.fill_missing`). Robot speed
    toward the person: the largest directed speed of each link's closest
    point toward its closest person point (capsule endpoint velocities by a
    finite difference of the forward kinematics along ``qd``). Stopping time
    of the current state: ``max_j |qd_j| / a_j`` (the monitor's hold); the
    stopping distance follows as ``v_r T_s / 2``.
    """
    from hrc_ompl.execution.ssm import SsmConfig, protective_separation, robot_speed_toward
    from hrc_ompl.geometry import segment_segment_closest
    from hrc_ompl.human import HumanModel, fill_missing
    from hrc_ompl.timing import DEFAULT_ACCELERATION_LIMITS

    human = human or HumanModel()
    cfg = ssm_config or SsmConfig()
    alim = np.asarray(
        DEFAULT_ACCELERATION_LIMITS if acceleration_limits is None else acceleration_limits
    )
    r_rob = np.asarray(robot.capsule_radii, dtype=np.float64)
    h = 1e-3

    def ssm(q, qd, pose, person_velocity) -> SsmReading:
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        filled = fill_missing(pose, None, model=human)
        if not np.all(filled.known):
            return SsmReading(-math.inf, math.nan, math.inf, {"unknown_person": 1.0})
        segs, radii = human.capsules(filled.positions, extra_m=filled.extra_m)
        caps = robot.capsules(np.stack([q, q + h * qd]))
        c0, c1 = caps[0], caps[1]
        vel = (c1 - c0) / h  # (L, 2, 3) endpoint velocities
        a0, a1 = c0[:, None, 0], c0[:, None, 1]
        b0, b1 = segs[None, :, 0], segs[None, :, 1]
        dist, s, t = segment_segment_closest(a0, a1, b0, b1)  # (L, K)
        signed = dist - r_rob[:, None] - radii[None, :]
        k = np.argmin(signed, axis=1)
        rows = np.arange(len(c0))
        s_k, t_k = s[rows, k], t[rows, k]
        p_rob = c0[:, 0] + s_k[:, None] * (c0[:, 1] - c0[:, 0])
        p_hum = segs[k, 0] + t_k[:, None] * (segs[k, 1] - segs[k, 0])
        v_rob = (1.0 - s_k)[:, None] * vel[:, 0] + s_k[:, None] * vel[:, 1]
        v_r = float(robot_speed_toward(p_rob, v_rob, p_hum))
        sep = float(signed.min())
        # Person speed toward the robot: joint velocities toward the closest robot point.
        i = int(np.argmin(signed[rows, k]))
        d = p_rob[i] - filled.positions
        n = np.linalg.norm(d, axis=-1)
        pv = np.asarray(person_velocity, dtype=np.float64)
        v_h = float(np.max(np.maximum(0.0, np.sum(pv * d, axis=-1) / np.maximum(n, 1e-9))))
        t_s = float(np.max(np.abs(qd) / alim))
        res = protective_separation(sep, v_r, config=cfg, human_speed_mps=v_h, stopping_time_s=t_s)
        return SsmReading(float(res.margin_m), sep, float(res.protective_m), res.as_dict())

    return ssm
