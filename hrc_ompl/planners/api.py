"""Plain-Python entry point: plan a joint path without building any OMPL object.

>>> res = plan_joint_path(start, goal, field, checker, time_limit_s=0.5, seed=1)   # doctest: +SKIP
>>> if res.ok: execute(res.path)                          # (N, 6), res.path[0] == start
... else: hold(res.reason)
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from numpy.typing import ArrayLike

from hrc_ompl._checks import as_float_array, require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.planners.config import ARRTstarConfig, PlanResult, PlanStatus
from hrc_ompl.planners.core import CoreResult, plan_arrtstar, tree_edges
from hrc_ompl.spaces import ompl_logging
from hrc_ompl.spaces.joint_space import path_length, unwrap_path
from hrc_ompl.validity.core import EdgeResolution, StateEvaluator

__all__ = ["PLANNER_NAMES", "plan_joint_path", "resolution_for", "to_plan_result"]

logger = logging.getLogger(__name__)

#: Planners :func:`plan_joint_path` accepts.
PLANNER_NAMES = ("arrtstar", "rrtconnect")

_RESOLUTIONS: dict[tuple, EdgeResolution] = {}


def resolution_for(robot, fraction: float = 0.5) -> EdgeResolution:
    """The :class:`EdgeResolution` of ``robot`` (lever arms computed once per URDF, cached)."""
    key = (type(robot).__name__, str(getattr(robot, "urdf_path", id(robot))), float(fraction))
    res = _RESOLUTIONS.get(key)
    if res is None:
        res = EdgeResolution.for_robot(robot, fraction=fraction)
        _RESOLUTIONS[key] = res
        logger.debug("edge resolution for %s: %s", key, res)
    return res


def _periodic(robot) -> np.ndarray:
    lo, hi = np.asarray(robot.lower), np.asarray(robot.upper)
    return (hi - lo) >= 2 * math.pi - 1e-9


def to_plan_result(
    core: CoreResult,
    start: np.ndarray,
    goal: np.ndarray,
    robot,
    *,
    elapsed_s: float,
    planner: str,
) -> PlanResult:
    """Turn a :class:`CoreResult` (wrapped path) into a :class:`PlanResult` (executable path)."""
    edges = tree_edges(core.trees, len(start)) if planner == "arrtstar" else None
    if core.status is not PlanStatus.EXACT_SOLUTION or core.path is None:
        return PlanResult(
            core.status,
            core.reason,
            None,
            elapsed_s,
            nodes_explored=core.nodes_explored,
            nodes_used=core.nodes_used,
            planner=planner,
            tree_edges=edges,
        )
    per = _periodic(robot)
    path, ok = unwrap_path(core.path, per, start=start, lower=robot.lower, upper=robot.upper)
    offset = path[-1] - goal
    reason = ""
    if not ok:
        return PlanResult(
            PlanStatus.TIMEOUT,
            "the path found leaves the joint limits once unwrapped from the start",
            None,
            elapsed_s,
            nodes_explored=core.nodes_explored,
            nodes_used=core.nodes_used,
            within_limits=False,
            planner=planner,
            tree_edges=edges,
        )
    if np.any(np.abs(offset) > 1e-9):
        reason = "goal reached modulo 2π (a joint crossed the ±π seam)"
    return PlanResult(
        PlanStatus.EXACT_SOLUTION,
        reason,
        path,
        elapsed_s,
        nodes_explored=core.nodes_explored,
        nodes_used=core.nodes_used,
        cost=core.cost,
        length_rad=path_length(path, per),
        goal_offset_rad=offset,
        within_limits=True,
        planner=planner,
        tree_edges=edges,
    )


def plan_joint_path(
    start: ArrayLike,
    goal: ArrayLike,
    field,
    checker,
    config: ARRTstarConfig | None = None,
    *,
    time_limit_s: float = 1.0,
    seed: int | None = None,
    planner: str = "arrtstar",
) -> PlanResult:
    """Plan a safe joint path from ``start`` to ``goal`` (the execution monitor's entry point).

    Parameters
    ----------
    start, goal : (6,) array
        Joint configurations (rad). ``start`` may be anywhere inside the
        URDF limits (e.g. 4.0 rad); it may have ``U >= τ`` (escape rule).
    field : RiskField or None
        The person's APF over the forecast horizon (None = no person).
    checker : CollisionChecker
        Workcell + self collision of the robot (``checker.robot`` is used).
    config : ARRTstarConfig, optional
        Planner settings (defaults reproduce the paper's operating point).
    time_limit_s : float
        Wall-clock cap (s).
    seed : int, optional
        Seed of A-RRT*'s generator; overrides ``config.seed`` (same seed,
        same path, unless the time limit cuts the search). **Ignored by
        ``"rrtconnect"``**: OMPL's RNG is process-global and
        ``ompl.util.RNG.setSeed`` only takes effect before the first OMPL
        random number of the process (any sampler, planner, or even
        ``RNG.getSeed()``); later calls only log "Random number generation
        already started". For repeatable RRTConnect runs call
        ``ompl.util.RNG.setSeed(s)`` once at process start, before building
        any OMPL object, and plan single-threaded in a fixed order.
    planner : {"arrtstar", "rrtconnect"}
        A-RRT* (batched, numpy) or OMPL's RRTConnect through the same
        validity checker and batched motion validator (for comparison).

    Returns
    -------
    PlanResult
        ``status`` EXACT_SOLUTION with ``path (N, 6)`` starting exactly at
        ``start``, or INVALID_START / INVALID_GOAL / TIMEOUT with a reason.
        Never raises for a planning failure; bad arguments raise
        :class:`~hrc_ompl.errors.InputError`.
    """
    t0 = time.perf_counter()
    cfg = config or ARRTstarConfig()
    if not isinstance(cfg, ARRTstarConfig):
        raise InputError(f"config must be an ARRTstarConfig or None, got {type(cfg).__name__}")
    if planner not in PLANNER_NAMES:
        raise InputError(f"planner must be one of {PLANNER_NAMES}, got {planner!r}")
    require_positive(time_limit_s, "time_limit_s")
    robot = getattr(checker, "robot", None)
    if robot is None:
        raise InputError("checker must have a .robot (a hrc_ompl.robot.CollisionChecker)")
    n = len(robot.joint_names)
    qs = as_float_array(start, "start", shape_tail=(n,))
    qg = as_float_array(goal, "goal", shape_tail=(n,))
    if qs.shape != (n,) or qg.shape != (n,):
        raise InputError(f"start and goal must have shape ({n},), got {qs.shape} and {qg.shape}")
    seed = cfg.seed if seed is None else seed
    if planner == "rrtconnect":
        return _plan_rrtconnect(qs, qg, field, checker, cfg, time_limit_s, seed, t0)
    for name, q in (("start", qs), ("goal", qg)):
        if np.any(q < robot.lower - 1e-9) or np.any(q > robot.upper + 1e-9):
            status = PlanStatus.INVALID_START if name == "start" else PlanStatus.INVALID_GOAL
            return PlanResult(status, f"{name} is outside the joint limits", None, 0.0)
    per = _periodic(robot)
    ev = StateEvaluator(
        checker, field, tau=cfg.tau, periodic=per, lower=robot.lower, upper=robot.upper
    )
    res = resolution_for(robot, cfg.resolution_fraction)
    low = np.where(per, -math.pi, robot.lower)
    high = np.where(per, math.pi, robot.upper)
    deadline = t0 + float(time_limit_s)
    core = plan_arrtstar(
        qs,
        qg,
        ev,
        res,
        cfg,
        rng=np.random.default_rng(seed),
        stop=lambda: time.perf_counter() >= deadline,
        low=low,
        high=high,
        limits=(np.asarray(robot.lower), np.asarray(robot.upper)),
    )
    out = to_plan_result(
        core, qs, qg, robot, elapsed_s=time.perf_counter() - t0, planner="arrtstar"
    )
    logger.debug(
        "A-RRT*: %s in %.1f ms, %d nodes (%d used), %s",
        out.status.name,
        out.planning_time_s * 1e3,
        out.nodes_explored,
        out.nodes_used,
        out.reason,
    )
    return out


def _plan_rrtconnect(qs, qg, field, checker, cfg, time_limit_s, seed, t0) -> PlanResult:
    """OMPL RRTConnect with the package's checker and batched motion validator."""
    from ompl import base as ob
    from ompl import geometric as og

    from hrc_ompl.objectives import path_cost
    from hrc_ompl.spaces import make_ur16e_space
    from hrc_ompl.validity import ApfValidityChecker, BatchedMotionValidator

    # OMPL's RNG is process-global and seeded once (RNG.setSeed is a no-op
    # with an error log after the first OMPL random number): ``seed`` cannot
    # make RRTConnect repeatable here, so it is deliberately ignored.
    del seed
    robot = checker.robot
    space = make_ur16e_space(robot)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    vc = ApfValidityChecker(si, checker, field, tau=cfg.tau)
    ss.setStateValidityChecker(vc)
    si.setMotionValidator(
        BatchedMotionValidator(si, vc, resolution_for(robot, cfg.resolution_fraction))
    )
    a, b = space.from_array(np.vstack([qs, qg]), si)
    ss.setStartAndGoalStates(a, b)
    ss.setPlanner(og.RRTConnect(si))
    free, risk = vc.evaluate_batch(np.vstack([qs, qg]))
    if not free[0] or not risk[0] < vc.tau:
        why = "start is in collision" if not free[0] else f"start is unsafe (U = {risk[0]:.3g})"
        return PlanResult(PlanStatus.INVALID_START, why, None, time.perf_counter() - t0,
                          planner="rrtconnect")  # fmt: skip
    if not free[1] or not risk[1] < vc.tau:
        why = "goal is in collision" if not free[1] else f"goal is unsafe (U = {risk[1]:.3g})"
        return PlanResult(PlanStatus.INVALID_GOAL, why, None, time.perf_counter() - t0,
                          planner="rrtconnect")  # fmt: skip
    status = ss.solve(float(time_limit_s))
    ompl_logging.pump()
    pd = ob.PlannerData(si)
    ss.getPlannerData(pd)
    nodes = pd.numVertices()
    ok = bool(status) and status.getStatus() == ob.PlannerStatus.EXACT_SOLUTION
    if not ok:
        return PlanResult(PlanStatus.TIMEOUT, f"RRTConnect: {status.asString()}",
                          None, time.perf_counter() - t0, nodes_explored=nodes,
                          planner="rrtconnect")  # fmt: skip
    path = ss.getSolutionPath()
    wrapped = space.to_array(path.getStates())
    core = CoreResult(PlanStatus.EXACT_SOLUTION, "", path=wrapped, nodes_explored=nodes,
                      nodes_used=len(wrapped))  # fmt: skip
    core.cost = path_cost(vc.evaluator, wrapped, resolution_for(robot, cfg.resolution_fraction),
                          risk_weight=cfg.risk_weight)  # fmt: skip
    result = to_plan_result(core, qs, qg, robot, elapsed_s=time.perf_counter() - t0,
                            planner="rrtconnect")  # fmt: skip
    # drop every OMPL object before returning (no nanobind leaks at exit)
    del path, pd, ss, si, vc, a, b, space
    return result
