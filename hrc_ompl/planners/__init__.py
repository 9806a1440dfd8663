"""A-RRT* (the paper's APF-guided RRT*) as an OMPL planner, its sampler, and a plain entry point.

Use it from OMPL (the planner reads everything from the SimpleSetup)::

    ss = make_simple_setup(start, goal, field, CollisionChecker(robot, Workcell()))
    ss.solve(0.5)                       # ARRTstar by default

or without OMPL objects (the execution monitor's way)::

    res = plan_joint_path(start, goal, field, checker, time_limit_s=0.5, seed=0)
"""

from hrc_ompl.planners.api import PLANNER_NAMES, plan_joint_path, resolution_for
from hrc_ompl.planners.arrtstar import ARRTstar
from hrc_ompl.planners.config import ARRTstarConfig, PlanResult, PlanStatus
from hrc_ompl.planners.core import CoreResult, TreeData, plan_arrtstar
from hrc_ompl.planners.sampler import GaussianGoalSampler
from hrc_ompl.planners.setup import OMPL_PLANNERS, make_planner, make_simple_setup, solution_path

__all__ = [
    "OMPL_PLANNERS",
    "PLANNER_NAMES",
    "ARRTstar",
    "ARRTstarConfig",
    "CoreResult",
    "GaussianGoalSampler",
    "PlanResult",
    "PlanStatus",
    "TreeData",
    "make_planner",
    "make_simple_setup",
    "plan_arrtstar",
    "plan_joint_path",
    "resolution_for",
    "solution_path",
]
