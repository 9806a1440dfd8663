"""Path length plus λ_H × APF risk integrated along the motion, for any OMPL planner.

For a straight joint-space motion ``q(s)``, ``s`` its arc length (rad,
Euclidean over the joints, modulo 2π on periodic joints),

    cost = ∫ (1 + λ_H · U(q(s))) ds = length + λ_H ∫ U ds,

evaluated with the trapezoid rule on the motion's checked points (the same
geometric resolution as the motion validator: one batched risk call per
motion, or per batch of motions with :func:`motion_costs`). ``λ_H`` is in
rad per unit of ``U``: with the default 0.05, moving through ``U = 20``
(the threshold τ) costs twice as much as moving through free space.

The objective is symmetric, its ``motionCostHeuristic`` is the length (a
lower bound, so BIT* and informed RRT* may prune with it), and
``stateCost(s)`` is ``λ_H · U(s)`` (the integrand above 1).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ompl import base as ob

from hrc_ompl._checks import require_positive
from hrc_ompl.errors import InputError
from hrc_ompl.validity import ApfValidityChecker, EdgeResolution, StateEvaluator, segment_points

__all__ = ["DEFAULT_RISK_WEIGHT", "ApfPathObjective", "motion_costs", "path_cost"]

#: λ_H (rad per unit of U) used when none is given.
DEFAULT_RISK_WEIGHT = 0.05


def motion_costs(
    evaluator: StateEvaluator,
    q1: ArrayLike,
    q2: ArrayLike,
    resolution: EdgeResolution,
    *,
    risk_weight: float = DEFAULT_RISK_WEIGHT,
) -> NDArray[np.float64]:
    """``(E,)`` cost ``length + λ_H ∫U ds`` of the segments ``q1 (E, n) -> q2 (E, n)``.

    One batched risk evaluation for all segments (their ends and checked
    points). Risk is evaluated even where the arm collides, so the cost is
    finite unless the person is unknown (then ``inf``).
    """
    lam = require_positive(risk_weight, "risk_weight", allow_zero=True)
    a = np.atleast_2d(np.asarray(q1, dtype=np.float64))
    b = np.atleast_2d(np.asarray(q2, dtype=np.float64))
    if a.shape != b.shape:
        raise InputError(f"q1 and q2 must have the same shape, got {a.shape} and {b.shape}")
    per = evaluator.periodic
    d = b - a
    d = np.where(per, d - 2 * math.pi * np.round(d / (2 * math.pi)), d)
    length = np.linalg.norm(d, axis=1)
    if lam == 0.0 or evaluator.field is None:
        return length
    pts, offsets, _ = segment_points(a, b, resolution, per)
    u = evaluator.evaluate(np.vstack([a, pts]), risk_where_colliding=True)[1]
    u_start, u_pts = u[: len(a)], u[len(a) :]
    out = np.empty(len(a))
    for e in range(len(a)):
        seq = np.concatenate([[u_start[e]], u_pts[offsets[e] : offsets[e + 1]]])
        m = len(seq) - 1
        integral = (seq[:-1] + seq[1:]).sum() * 0.5 * length[e] / m
        out[e] = length[e] + lam * integral
    return out


def path_cost(
    evaluator: StateEvaluator,
    path: ArrayLike,
    resolution: EdgeResolution,
    *,
    risk_weight: float = DEFAULT_RISK_WEIGHT,
) -> float:
    """Cost of a waypoint path ``(N, n)``: the sum of its segments' :func:`motion_costs`."""
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or len(p) < 1:
        raise InputError(f"path must have shape (N, n) with N >= 1, got {p.shape}")
    if len(p) < 2:
        return 0.0
    return float(motion_costs(evaluator, p[:-1], p[1:], resolution, risk_weight=risk_weight).sum())


class ApfPathObjective(ob.OptimizationObjective):
    """OMPL objective: path length + λ_H × ∫ U ds (see the module notes).

    Parameters
    ----------
    si : ompl.base.SpaceInformation
    validity : ApfValidityChecker
        Supplies the risk field (and follows its ``set_field``).
    risk_weight : float
        λ_H (rad per unit of U), >= 0.
    resolution : EdgeResolution, optional
        Integration points per motion; default that of the checker's robot.
    """

    def __init__(
        self,
        si: ob.SpaceInformation,
        validity: ApfValidityChecker,
        *,
        risk_weight: float = DEFAULT_RISK_WEIGHT,
        resolution: EdgeResolution | None = None,
    ) -> None:
        super().__init__(si)
        if not isinstance(validity, ApfValidityChecker):
            raise InputError(
                f"validity must be an ApfValidityChecker, got {type(validity).__name__}"
            )
        self.risk_weight = require_positive(risk_weight, "risk_weight", allow_zero=True)
        self.space = validity.space
        self.evaluator = validity.evaluator
        if resolution is None:
            resolution = EdgeResolution.for_robot(validity.collision_checker.robot)
        self.resolution = resolution
        self.n_motions = 0

    # -- batched API ---------------------------------------------------------
    def motion_cost_batch(self, q1: ArrayLike, q2: ArrayLike) -> NDArray[np.float64]:
        """``(E,)`` motion costs of ``q1 (E, 6) -> q2 (E, 6)``."""
        self.n_motions += len(np.atleast_2d(q1))
        return motion_costs(self.evaluator, q1, q2, self.resolution, risk_weight=self.risk_weight)

    def path_cost(self, path: ArrayLike) -> float:
        """Cost of a waypoint path ``(N, 6)``."""
        return path_cost(self.evaluator, path, self.resolution, risk_weight=self.risk_weight)

    # -- OMPL virtuals -------------------------------------------------------
    def stateCost(self, state: ob.State) -> ob.Cost:
        q = self.space.state_to_array(state)[None]
        u = self.evaluator.evaluate(q, risk_where_colliding=True)[1][0]
        return ob.Cost(float(self.risk_weight * u))

    def motionCost(self, s1: ob.State, s2: ob.State) -> ob.Cost:
        q1 = self.space.state_to_array(s1)[None]
        q2 = self.space.state_to_array(s2)[None]
        return ob.Cost(float(self.motion_cost_batch(q1, q2)[0]))

    def motionCostHeuristic(self, s1: ob.State, s2: ob.State) -> ob.Cost:
        q1 = self.space.state_to_array(s1)
        q2 = self.space.state_to_array(s2)
        return ob.Cost(float(np.linalg.norm(self.space.joint_difference(q1, q2))))

    def getDescription(self) -> str:
        return f"path length + {self.risk_weight:g} x APF risk integral"
