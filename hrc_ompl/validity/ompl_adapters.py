"""OMPL adapters: the APF-gated validity checker and the batched motion validator.

Both override OMPL's virtuals under their C++ names and hand off at once to
the batched numpy engine in :mod:`hrc_ompl.validity.core`:

- :class:`ApfValidityChecker` — ``isValid(state)`` is
  ``is_valid_batch(q[None])[0]``: inside the bounds, collision-free with the
  workcell and itself, and ``U(q) < τ``. ``clearance(state)`` is the
  robot–human distance (m) over the forecast.
- :class:`BatchedMotionValidator` — ``checkMotion(s1, s2)`` checks the
  segment's interpolated states (at the geometric resolution of
  :class:`~hrc_ompl.validity.core.EdgeResolution`) in one batched call.

Neither keeps a reference to the :class:`ompl.base.SpaceInformation` it is
built with (OMPL keeps a raw pointer), so no reference cycle through C++
keeps objects alive at interpreter exit.
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ompl import base as ob

from hrc_ompl.errors import InputError
from hrc_ompl.spaces import JointStateSpace
from hrc_ompl.validity.core import (
    EdgeResolution,
    StateEvaluator,
    check_segments,
)

__all__ = ["ApfValidityChecker", "BatchedMotionValidator"]


def _joint_space(si: ob.SpaceInformation) -> JointStateSpace:
    space = si.getStateSpace()
    if not isinstance(space, JointStateSpace):
        raise InputError(
            "the SpaceInformation's state space must be a JointStateSpace "
            f"(hrc_ompl.spaces.make_ur16e_space), got {type(space).__name__}"
        )
    return space


class ApfValidityChecker(ob.StateValidityChecker):
    """Valid iff in bounds, collision-free and ``U(q) < τ`` (batched underneath).

    Parameters
    ----------
    si : ompl.base.SpaceInformation
        Of a :class:`~hrc_ompl.spaces.JointStateSpace`.
    checker : CollisionChecker
        Static workcell + self collision (``in_collision``, ``distance``).
    field : RiskField, optional
        The person's APF; None plans without a person.
    tau : float, optional
        Threshold override (default ``field.tau``).
    collision_margin_m : float
        Required clearance from the workcell (m; 0 = plain collision test).

    Attributes
    ----------
    evaluator : StateEvaluator
        The numpy engine (shared with the motion validator and A-RRT*).
    space : JointStateSpace
    """

    def __init__(
        self, si: ob.SpaceInformation, checker, field=None, *, tau=None, collision_margin_m=0.0
    ) -> None:
        super().__init__(si)
        self.space = _joint_space(si)
        self.evaluator = StateEvaluator(
            checker,
            field,
            tau=tau,
            lower=self.space.bounds_low,
            upper=self.space.bounds_high,
            periodic=self.space.periodic,
            collision_margin_m=collision_margin_m,
        )
        self._relaxed = False

    @contextmanager
    def relaxed(self):
        """Within the block ``isValid`` ignores the risk (bounds and collision only).

        A-RRT* reads its start through OMPL's planner input states, which skip
        states that ``isValid`` rejects; a collision-free start with
        ``U >= τ`` must still reach the planner (the escape rule).
        """
        old, self._relaxed = self._relaxed, True
        try:
            yield self
        finally:
            self._relaxed = old

    # -- batched API (not OMPL) ----------------------------------------------
    @property
    def tau(self) -> float:
        """The APF threshold τ in use."""
        return self.evaluator.tau

    @property
    def field(self):
        """The current risk field (None = no person)."""
        return self.evaluator.field

    @property
    def collision_checker(self):
        """The workcell/self :class:`CollisionChecker`."""
        return self.evaluator.checker

    def set_field(self, field) -> None:
        """Use a new risk field (e.g. a new forecast) from now on."""
        self.evaluator.set_field(field)

    def evaluate_batch(self, q: ArrayLike) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """``free (B,)`` and risk ``U (B,)`` for ``q (B, 6)`` (U is inf where not free)."""
        return self.evaluator.evaluate(q)

    def is_valid_batch(self, q: ArrayLike) -> NDArray[np.bool_]:
        """``(B,)`` True where free and ``U < τ``."""
        return self.evaluator.is_valid(q)

    def risk_batch(self, q: ArrayLike) -> NDArray[np.float64]:
        """``(B,)`` APF risk ``U`` (computed even where colliding)."""
        return self.evaluator.evaluate(q, risk_where_colliding=True)[1]

    def clearance_batch(self, q: ArrayLike) -> NDArray[np.float64]:
        """``(B,)`` robot–human distance over the forecast (m)."""
        return self.evaluator.clearance(q)

    # -- OMPL virtuals -------------------------------------------------------
    def isValid(self, state: ob.State) -> bool:
        """OMPL: one state through the batched path (the slow per-state path)."""
        q = self.space.state_to_array(state)[None]
        if self._relaxed:
            return bool(self.evaluator.evaluate(q)[0][0])
        return bool(self.evaluator.is_valid(q)[0])

    def clearance(self, state: ob.State) -> float:
        """OMPL: robot–human distance (m); inf without a person."""
        return float(self.evaluator.clearance(self.space.state_to_array(state)[None])[0])


class BatchedMotionValidator(ob.MotionValidator):
    """Checks a motion's interpolated states in one batched call.

    Parameters
    ----------
    si : ompl.base.SpaceInformation
    validity : ApfValidityChecker
        Supplies the evaluator (collision + risk).
    resolution : EdgeResolution, optional
        Default :meth:`EdgeResolution.for_robot` of the checker's robot.

    Notes
    -----
    Like OMPL's ``DiscreteMotionValidator``, ``checkMotion(s1, s2)`` assumes
    ``s1`` is valid and checks the points after it up to and including
    ``s2`` (lazily: a few probes, then collision everywhere, then the risk,
    stopping at the first violation — :func:`~hrc_ompl.validity.check_segments`).
    Its collision margin is the validity checker's. The ``lastValid``
    overload is not overridable through the ``ompl`` 2.0 wheel; its
    trampoline maps it onto this one.
    """

    def __init__(
        self,
        si: ob.SpaceInformation,
        validity: ApfValidityChecker,
        resolution: EdgeResolution | None = None,
    ) -> None:
        super().__init__(si)
        if not isinstance(validity, ApfValidityChecker):
            raise InputError(
                f"validity must be an ApfValidityChecker, got {type(validity).__name__}"
            )
        self.space = validity.space
        self.validity = validity
        if resolution is None:
            resolution = EdgeResolution.for_robot(validity.collision_checker.robot)
        self.resolution = resolution
        self.n_checked = 0
        self.n_valid = 0

    def check_motion_batch(
        self, q1: ArrayLike, q2: ArrayLike, *, escape: bool = False
    ) -> NDArray[np.bool_]:
        """``(E,)`` True where segment ``q1[e] -> q2[e]`` is admissible.

        Parameters
        ----------
        q1, q2 : (E, 6) or (6,) array
            Segment ends (rad).
        escape : bool
            Apply the escape rule (start may have ``U >= τ``); default strict.
        """
        a = np.atleast_2d(np.asarray(q1, dtype=np.float64))
        b = np.atleast_2d(np.asarray(q2, dtype=np.float64))
        ev = self.validity.evaluator
        # with the escape rule the start's own risk decides; strict: as if below τ
        u0 = ev.evaluate(a, risk_where_colliding=True)[1] if escape else np.zeros(len(a))
        chk = check_segments(ev, a, b, self.resolution, escape=escape, u0=u0, complete_only=True)
        out = np.array([chk.complete(e) for e in range(len(a))], dtype=bool)
        self.n_checked += len(a)
        self.n_valid += int(out.sum())
        return out

    def checkMotion(self, s1: ob.State, s2: ob.State, *_ignored) -> bool:
        """OMPL: the segment ``s1 -> s2`` (one batched call)."""
        q1 = self.space.state_to_array(s1)
        q2 = self.space.state_to_array(s2)
        return bool(self.check_motion_batch(q1[None], q2[None])[0])

    @property
    def valid_fraction(self) -> float:
        """Fraction of checked motions that were valid (nan before any)."""
        return self.n_valid / self.n_checked if self.n_checked else math.nan
