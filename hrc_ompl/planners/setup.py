"""``make_simple_setup``: an OMPL SimpleSetup with every hrc-ompl part plugged in."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ompl import base as ob
from ompl import geometric as og

from hrc_ompl._checks import as_float_array
from hrc_ompl.errors import InputError
from hrc_ompl.objectives import ApfPathObjective
from hrc_ompl.planners.api import resolution_for
from hrc_ompl.planners.arrtstar import ARRTstar
from hrc_ompl.planners.config import ARRTstarConfig
from hrc_ompl.planners.sampler import GaussianGoalSampler
from hrc_ompl.spaces import JointStateSpace, make_ur16e_space, unwrap_path
from hrc_ompl.validity import ApfValidityChecker, BatchedMotionValidator

__all__ = ["OMPL_PLANNERS", "make_planner", "make_simple_setup", "solution_path"]

#: Planner names :func:`make_planner` knows (besides ``"ARRTstar"``).
OMPL_PLANNERS = ("RRTConnect", "RRTstar", "BITstar", "InformedRRTstar", "RRT", "KPIECE1")


def make_planner(name: str, si: ob.SpaceInformation, config: ARRTstarConfig | None = None):
    """A planner by name: ``"ARRTstar"`` or one of :data:`OMPL_PLANNERS`."""
    if name == "ARRTstar":
        return ARRTstar(si, config)
    if name not in OMPL_PLANNERS:
        raise InputError(f"planner must be 'ARRTstar' or one of {OMPL_PLANNERS}, got {name!r}")
    return getattr(og, name)(si)


def make_simple_setup(
    start: ArrayLike,
    goal: ArrayLike,
    field,
    checker,
    *,
    planner: str | ob.Planner | None = "ARRTstar",
    config: ARRTstarConfig | None = None,
    motion_validator: str = "batched",
    objective: bool = True,
    sampler: bool = True,
    continuous: bool = True,
    tau: float | None = None,
    collision_margin_m: float = 0.0,
) -> og.SimpleSetup:
    """A ready SimpleSetup: UR16e joint space, APF validity, motion validator, objective, planner.

    Parameters
    ----------
    start, goal : (6,) array
        Joint configurations (rad).
    field : RiskField or None
        The person's APF (None = no person).
    checker : CollisionChecker
        Workcell + self collision (``checker.robot`` gives the joint space).
    planner : str, ompl.base.Planner or None
        ``"ARRTstar"`` (default), an OMPL planner name (:data:`OMPL_PLANNERS`),
        a planner instance, or None for OMPL's default choice.
    config : ARRTstarConfig, optional
        A-RRT* settings; also the sampler's and the objective's (λ_H).
    motion_validator : {"batched", "discrete"}
        ``"batched"``: :class:`BatchedMotionValidator`; ``"discrete"``:
        OMPL's own per-state ``DiscreteMotionValidator`` with its segment
        length set from the same geometric resolution (OMPL's default of 1 %
        of the extent is far too coarse next to a person).
    objective : bool
        Set :class:`ApfPathObjective` (path length + λ_H × risk).
    sampler : bool
        Register :class:`GaussianGoalSampler` as the valid-state sampler.
    continuous : bool
        Periodic joints (modulo-2π steering) as in the paper.
    tau : float, optional
        Threshold of the validity checker (default ``config.tau`` or the
        field's τ).
    collision_margin_m : float
        Workcell clearance the validity checker demands of every state (m).

    Returns
    -------
    ompl.geometric.SimpleSetup
        Its validity checker is ``ss.getStateValidityChecker()`` (an
        :class:`ApfValidityChecker`), its planner ``ss.getPlanner()``.
    """
    cfg = config or ARRTstarConfig()
    robot = checker.robot
    space = make_ur16e_space(robot, continuous=continuous)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    vc = ApfValidityChecker(si, checker, field, tau=cfg.tau if tau is None else tau,
                            collision_margin_m=collision_margin_m)  # fmt: skip
    ss.setStateValidityChecker(vc)
    resolution = resolution_for(robot, cfg.resolution_fraction)
    if motion_validator == "batched":
        si.setMotionValidator(BatchedMotionValidator(si, vc, resolution))
    elif motion_validator == "discrete":
        si.setStateValidityCheckingResolution(
            resolution.ompl_segment_fraction(space.getMaximumExtent())
        )
    else:
        raise InputError(
            f"motion_validator must be 'batched' or 'discrete', got {motion_validator!r}"
        )
    if objective:
        ss.setOptimizationObjective(
            ApfPathObjective(si, vc, risk_weight=cfg.risk_weight, resolution=resolution)
        )
    qs = as_float_array(start, "start", shape_tail=(space.dimension,))
    qg = as_float_array(goal, "goal", shape_tail=(space.dimension,))
    if sampler:
        si.setValidStateSamplerAllocator(GaussianGoalSampler.allocator(vc, qg, cfg))
    a, b = space.from_array(np.vstack([qs, qg]), si)
    ss.setStartAndGoalStates(a, b)
    if isinstance(planner, str):
        ss.setPlanner(make_planner(planner, si, cfg))
    elif planner is not None:
        ss.setPlanner(planner)
    return ss


def solution_path(
    ss: og.SimpleSetup, start: ArrayLike | None = None, *, unwrap: bool = True
) -> NDArray[np.float64]:
    """The SimpleSetup's solution as ``(N, 6)`` joint values.

    With ``unwrap`` (default) the path is the continuous one the robot
    executes from ``start`` (default: the first waypoint); otherwise the
    wrapped OMPL values.
    """
    space = ss.getStateSpace()
    if not isinstance(space, JointStateSpace):
        raise InputError(f"expected a JointStateSpace, got {type(space).__name__}")
    q = space.to_array(ss.getSolutionPath().getStates())
    if not unwrap:
        return q
    out, _ = unwrap_path(q, space.periodic, start=start)
    return out
